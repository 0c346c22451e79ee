// Monte Carlo of the systematic calibration against the simulator's truth:
// for each IMU and procedure, N seeds (a new unit and new noise each), the
// rms error of every term over its rms reported 1-sigma (should lie in
// 0.8-1.25) and the largest |error|/sigma.
//   build/bench/systematic_montecarlo_study [trials=100] [rates|increments]
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "systematic_support.hpp"

using namespace strapcal;
using namespace strapcal::sys_study;

int main(int argc, char** argv) {
  const int trials = argc > 1 ? std::atoi(argv[1]) : 100;
  const SampleOutput output = argc > 2 ? ParseSampleOutput(argv[2]) : SampleOutput::kIncrements;
  const char* imus[] = {"nav-fog", "tactical-fog"};
  const char* procs[] = {"sys19", "hand-sequence"};
  std::printf("systematic Monte Carlo: %d trials per case, %s, 200 Hz, 43.88 deg\n", trials, ToString(output));
  double lo = 1e9, hi = 0;
  for (const char* imu : imus)
    for (const char* proc : procs) {
      const auto t0 = std::chrono::steady_clock::now();
      MonteCarlo mc;
      int failed = 0;
      double chi2dof = 0;
      for (int s = 1; s <= trials; ++s) {
        const SimRun run = Simulated(imu, proc, 1000 + s, output);
        SystematicOptions o;
        o.samples = output;
        try {
          const SystematicResult res =
              SystematicCalibrate(run.rec, RestsFromSession(run.session, run.rec, output), run.session.site.value(),
                                  run.session.nominal.value(), o);
          mc.Add(res, TruthTerms(res, run.truth), 3.5);
          chi2dof += res.chi2 / res.dof / trials;
        } catch (const std::exception& e) {
          ++failed;
          std::printf("  seed %d: %s\n", 1000 + s, e.what());
        }
      }
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("\n%s on %s: %d trials (%d failed), mean chi2/dof %.3f, worst |z| %.2f, %d of %zu |z| > 3.5, %.1f s\n",
                  imu, proc, mc.trials, failed, chi2dof, mc.worst_z, mc.beyond, mc.trials * mc.names.size(), secs);
      std::printf("  %-26s %12s %12s %8s %8s\n", "term", "rms error", "rms sigma", "ratio", "max|z|");
      for (std::size_t i = 0; i < mc.names.size(); ++i) {
        const auto [k, unit] = Eng(mc.names[i]);
        std::printf("  %-26s %12.4g %12.4g %8.3f %8.2f  %s\n", mc.names[i].c_str(), mc.RmsErr(i) * k, mc.RmsSd(i) * k,
                    mc.Ratio(i), mc.max_z[i], unit);
        lo = std::min(lo, mc.Ratio(i));
        hi = std::max(hi, mc.Ratio(i));
      }
    }
  std::printf("\nratio range over all terms and cases: %.3f to %.3f (acceptance 0.8 to 1.25)\n", lo, hi);
  return 0;
}
