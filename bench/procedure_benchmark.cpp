// Whole calibration of a recording by procedure (calibrate.hpp,
// options.procedure): detection, recognition and both triads, on a 146 s
// 100 Hz simulated Ferraris recording and on the imu_tk Xsens pair. Baseline
// from the same run: static detection alone on the same recordings.
// Run: build/bench/procedure_benchmark [XSENS_DIR]  (default build/test_data/imu_tk_xsens)
#include <benchmark/benchmark.h>

#include <filesystem>

#include "strapcal/calibrate.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/simulator.hpp"

using namespace strapcal;

namespace {

const Recording& Ferraris() {
  static const Recording rec = [] {
    Recording r;
    SimulationOptions o;
    o.rate_hz = 100;
    Simulate(MakeImuPreset("mems", 1), ProcedurePreset("ferraris", 45), Site::At(45, 100), o,
             [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
               r.t.push_back(t);
               r.gyro.push_back(g);
               r.accel.push_back(a);
             },
             nullptr);
    return r;
  }();
  return rec;
}

const Recording* Xsens() {
  static const std::optional<Recording> rec = []() -> std::optional<Recording> {
    const std::string dir = "test_data/imu_tk_xsens";
    if (!std::filesystem::exists(dir + "/xsens_acc.mat")) return std::nullopt;
    return ReadRecording({dir + "/xsens_acc.mat", dir + "/xsens_gyro.mat"}, ReaderOptions{});
  }();
  return rec ? &*rec : nullptr;
}

CalibrateOptions Options() {
  CalibrateOptions o;
  o.procedure = RecordedProcedure::kAuto;
  o.latitude_deg = 45;
  return o;
}

void BM_DetectFerraris(benchmark::State& st) {
  StaticDetectorOptions d;
  d.init_s = 0;
  d.criterion_model = "m6";
  d.min_intervals = 6;
  for (auto _ : st) benchmark::DoNotOptimize(DetectStatic(Ferraris(), d));
}
void BM_CalibrateFerraris(benchmark::State& st) {
  for (auto _ : st) benchmark::DoNotOptimize(Calibrate(Ferraris(), Options()));
}
void BM_DetectXsens(benchmark::State& st) {
  if (!Xsens()) return st.SkipWithError("run from the build directory (needs test_data/imu_tk_xsens)");
  StaticDetectorOptions d;
  d.init_s = 0;
  d.criterion_model = "m6";
  d.min_intervals = 6;
  for (auto _ : st) benchmark::DoNotOptimize(DetectStatic(*Xsens(), d));
}
void BM_CalibrateXsens(benchmark::State& st) {
  if (!Xsens()) return st.SkipWithError("run from the build directory (needs test_data/imu_tk_xsens)");
  CalibrateOptions o = Options();
  o.gravity_mps2 = 9.80665;
  for (auto _ : st) benchmark::DoNotOptimize(Calibrate(*Xsens(), o));
}

}  // namespace

BENCHMARK(BM_DetectFerraris)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CalibrateFerraris)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectXsens)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CalibrateXsens)->Unit(benchmark::kMillisecond);
