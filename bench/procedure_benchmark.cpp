// Whole calibration of a recording by procedure (calibrate.hpp,
// options.procedure): detection, recognition and both triads, on a 146 s
// 100 Hz simulated Ferraris recording and on the imu_tk Xsens pair. Baseline
// from the same run: static detection alone on the same recordings.
// The gyro fit by rotation integration alone on the Xsens rests, by thread
// count (Arg; 1 is the baseline), wall and CPU time of all threads.
// Run: build/bench/procedure_benchmark [XSENS_DIR]  (default build/test_data/imu_tk_xsens)
#include <benchmark/benchmark.h>

#include <filesystem>

#include "strapcal/calibrate.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/rotation_integration.hpp"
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

void BM_RotationIntegrationXsens(benchmark::State& st) {
  if (!Xsens()) return st.SkipWithError("run from the build directory (needs test_data/imu_tk_xsens)");
  static const auto fixture = [] {
    StaticDetectorOptions d;
    d.init_s = 50;
    d.reference = 9.81744;
    const StaticDetection det = DetectStatic(*Xsens(), d);
    std::vector<PositionMean> means;
    for (const auto& iv : det.intervals) means.push_back(iv.mean);
    NormOptions no;
    no.model = NormModel::kM9;
    return std::make_pair(det.intervals, NormLM(Sensor::kAccel, means, 9.81744,
                                                EllipsoidPrior(Sensor::kAccel, means, 9.81744), no));
  }();
  RotationIntegrationOptions o;
  o.threads = static_cast<unsigned>(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(RotationIntegrationGyro(*Xsens(), fixture.first, fixture.second, o));
}

}  // namespace

BENCHMARK(BM_RotationIntegrationXsens)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectFerraris)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CalibrateFerraris)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DetectXsens)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_CalibrateXsens)->Unit(benchmark::kMillisecond);
