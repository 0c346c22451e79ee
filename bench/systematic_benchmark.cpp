// Systematic calibration throughput and memory: the 19-position sequence with
// rests stretched to 190 s (3652 s, 730 k samples at 200 Hz, nav-fog
// increments) and the plain 592-s sys19. Baselines from the same run: the
// strapdown navigation alone over the same samples, and the simulation.
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include "strapcal/simulator.hpp"
#include "strapcal/systematic.hpp"
#include "systematic_support.hpp"

using namespace strapcal;

namespace {

double PeakRssMb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;  // KiB on Linux
}

struct Data {
  Recording rec;
  Session session;
  SimulationTruth truth;
};

Procedure Stretched(double rest_s) {
  Procedure p = ProcedurePreset("sys19", 43.88);
  for (std::size_t i = 1; i < p.steps.size(); ++i) p.steps[i].duration_s = rest_s;
  p.name = "sys19-long";
  return p;
}

Data Make(const Procedure& p, SampleOutput output = SampleOutput::kIncrements) {
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions o;
  o.seed = 1;
  o.output = output;
  Data d;
  d.session = Simulate(MakeImuPreset("nav-fog", 1), p, site, o,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         d.rec.t.push_back(t);
                         d.rec.gyro.push_back(g);
                         d.rec.accel.push_back(a);
                       },
                       &d.truth);
  return d;
}

const Data& Hour() {
  static const Data d = Make(Stretched(190));
  return d;
}
const Data& Sys19() {
  static const Data d = Make(ProcedurePreset("sys19", 43.88));
  return d;
}

void Calibrate(benchmark::State& st, const Data& d) {
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  const auto rests = RestsFromSession(d.session, d.rec, o.samples);
  const double rss_before = PeakRssMb();
  int passes = 0;
  std::size_t samples = 0;
  double max_z = 0;
  for (auto _ : st) {
    const SystematicResult r = SystematicCalibrate(d.rec, rests, d.session.site.value(), d.session.nominal.value(), o);
    passes = r.passes;
    samples = r.samples;
    const auto truth = sys_study::TruthTerms(r, d.truth);  // the result is right, not only fast
    for (const auto& t : r.terms) max_z = std::max(max_z, std::abs(t.value - truth.at(t.name)) / t.sd);
    benchmark::DoNotOptimize(r.terms.data());
  }
  st.counters["max_abs_z"] = max_z;
  st.counters["samples"] = static_cast<double>(samples);
  st.counters["passes"] = passes;
  st.counters["samples_per_s"] =
      benchmark::Counter(static_cast<double>(samples) * static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
  st.counters["pass_samples_per_s"] = benchmark::Counter(
      static_cast<double>(samples) * passes * static_cast<double>(st.iterations()), benchmark::Counter::kIsRate);
  st.counters["peak_rss_MB_before"] = rss_before;
  st.counters["peak_rss_MB_after"] = PeakRssMb();
}

void BM_SystematicOneHour200Hz(benchmark::State& st) { Calibrate(st, Hour()); }
void BM_SystematicSys19(benchmark::State& st) { Calibrate(st, Sys19()); }

// Baseline: the strapdown navigation alone over the hour's samples (one pass, no filter).
void BM_StrapdownOnlyOneHour(benchmark::State& st) {
  const Data& d = Hour();
  const TriadModel& g = d.session.nominal.value().gyro;
  const TriadModel& a = d.session.nominal.value().accel;
  for (auto _ : st) {
    Strapdown nav(d.session.site.value(), Eigen::Matrix3d::Identity());
    for (std::size_t k = 1; k < d.rec.size(); ++k) {
      const double dt = d.rec.t[k] - d.rec.t[k - 1];
      nav.Update((d.rec.gyro[k] - g.bias * dt).cwiseQuotient(g.scale_factor),
                 (d.rec.accel[k] - a.bias * dt).cwiseQuotient(a.scale_factor), dt);
    }
    benchmark::DoNotOptimize(nav.velocity());
  }
  st.counters["samples_per_s"] = benchmark::Counter(static_cast<double>(d.rec.size()) * st.iterations(),
                                                    benchmark::Counter::kIsRate);
}

// Baseline: simulating the same hour in memory (arg 1: increments, 0: rates).
void BM_SimulateOneHour(benchmark::State& st) {
  const Procedure p = Stretched(190);
  std::size_t n = 0;
  for (auto _ : st) {
    const Data d = Make(p, st.range(0) ? SampleOutput::kIncrements : SampleOutput::kRates);
    n = d.rec.size();
    benchmark::DoNotOptimize(d.rec.t.data());
  }
  st.counters["samples_per_s"] = benchmark::Counter(static_cast<double>(n) * st.iterations(), benchmark::Counter::kIsRate);
}

}  // namespace

BENCHMARK(BM_SystematicOneHour200Hz)->Unit(benchmark::kSecond)->Iterations(2);
BENCHMARK(BM_SystematicSys19)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_StrapdownOnlyOneHour)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_SimulateOneHour)->Arg(1)->Arg(0)->Unit(benchmark::kSecond)->Iterations(1);
