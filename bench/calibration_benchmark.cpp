// Calibration time once the position means are taken (6 and 24 positions),
// and Monte Carlo throughput including the simulation of each trial.
#include <benchmark/benchmark.h>

#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"

using namespace strapcal;

namespace {

struct Data {
  Session session;
  std::vector<PositionMean> pos;
};

Data Make(const std::string& procedure, double rate_hz = 10, double dwell_s = 300, std::uint64_t seed = 1) {
  const Site site = Site::At(43.88, 220.0);
  const ImuPreset imu = MakeImuPreset("paper-fog", seed);
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = rate_hz;
  o.dwell_s = dwell_s;
  o.placement_error_deg = 1.0;
  Recording rec;
  Data d;
  d.session = Simulate(imu, ProcedurePreset(procedure, site.latitude_deg), site, o,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         rec.t.push_back(t);
                         rec.gyro.push_back(g);
                         rec.accel.push_back(a);
                       },
                       nullptr);
  d.pos = AveragePositions(rec, d.session, 2.0, 20, &*d.session.nominal);
  return d;
}

const Data& Best6() {
  static const Data d = Make("best6");
  return d;
}
const Data& Paper24() {
  static const Data d = Make("paper24");
  return d;
}

void BM_NormIterativeGyro6(benchmark::State& st) {
  const Data& d = Best6();
  for (auto _ : st)
    benchmark::DoNotOptimize(NormIterative(Sensor::kGyro, d.pos, d.session.site->earth_rate_radps, d.session.nominal->gyro, {}));
}
void BM_NormLmAccelM6(benchmark::State& st) {
  const Data& d = st.range(0) == 6 ? Best6() : Paper24();
  for (auto _ : st)
    benchmark::DoNotOptimize(NormLM(Sensor::kAccel, d.pos, d.session.site->gravity_mps2, d.session.nominal->accel, {}));
}
void BM_NormLmAccelM9Paper24(benchmark::State& st) {
  const Data& d = Paper24();
  NormOptions o;
  o.model = NormModel::kM9;
  for (auto _ : st)
    benchmark::DoNotOptimize(NormLM(Sensor::kAccel, d.pos, d.session.site->gravity_mps2, d.session.nominal->accel, o));
}
void BM_TiltAidedGyro6(benchmark::State& st) {
  const Data& d = Best6();
  const TriadCalibration a = NormLM(Sensor::kAccel, d.pos, d.session.site->gravity_mps2, d.session.nominal->accel, {});
  for (auto _ : st) benchmark::DoNotOptimize(TiltAidedGyro(d.pos, a, *d.session.site, d.session.nominal->gyro, {}));
}
void BM_KnownAttitudeAccel24(benchmark::State& st) {
  const Data& d = Paper24();
  for (auto _ : st) benchmark::DoNotOptimize(KnownAttitudeCalibrate(d.pos, *d.session.site, {}));
}
// One Monte Carlo trial: simulate best6 (300 s per position at 10 Hz, 1-degree
// placement errors), average, calibrate accelerometers and gyros.
void BM_MonteCarloTrialBest6(benchmark::State& st) {
  std::uint64_t seed = 1;
  for (auto _ : st) {
    const Data d = Make("best6", 10, 300, ++seed);
    benchmark::DoNotOptimize(NormLM(Sensor::kAccel, d.pos, d.session.site->gravity_mps2, d.session.nominal->accel, {}));
    benchmark::DoNotOptimize(
        NormIterative(Sensor::kGyro, d.pos, d.session.site->earth_rate_radps, d.session.nominal->gyro, {}));
  }
  st.SetItemsProcessed(st.iterations());
}

}  // namespace

BENCHMARK(BM_NormIterativeGyro6)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NormLmAccelM6)->Arg(6)->Arg(24)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_NormLmAccelM9Paper24)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TiltAidedGyro6)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_KnownAttitudeAccel24)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MonteCarloTrialBest6)->Unit(benchmark::kMillisecond);
