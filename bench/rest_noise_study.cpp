// Diagnosis of the noise model of the position means (issue 20, docs/theory.md
// §15.8): over many simulated sessions of an IMU preset,
//  (a) the covariance of the position means predicted from the TRUE noise
//      figures (MeanCovarianceFromSpec) against the Monte Carlo of the simulated
//      means: mean of e'C⁻¹e/(P−1) over the first P−1 positions (1 when the
//      model is right; C is relative to the session bias, of rank P−1), and the
//      mean ratio of the Monte Carlo variances to the model's, per triad;
//  (b) each term fitted to the rests (FitRestNoise, no prior) averaged over the
//      trials against the preset's truth: the mean of fit/truth and of
//      (fit − truth)/σ, and how often the rests determine the term.
//
//   build/bench/rest_noise_study IMU PROCEDURE DWELL_S TRIALS [TERMS] [MIN_VALUE_TO_SD] [RATE_HZ]
//   TERMS: which of the truth's terms to keep, e.g. "wb" (white + bias
//   instability; the default "wbkq" keeps all three and the quantization).
//   MIN_VALUE_TO_SD: RestNoiseOptions::min_value_to_sd of the fits (default: its default).
//   PRIOR_RELATIVE_SD (after RATE_HZ): RestNoiseOptions::prior_relative_sd of the correlated fit.
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "strapcal/imu_presets.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"
#include "simulated_session.hpp"

using namespace strapcal;

int main(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: %s IMU PROCEDURE DWELL_S TRIALS [TERMS]\n", argv[0]);
    return 2;
  }
  const std::string imu_name = argv[1], proc_name = argv[2];
  const double dwell = std::atof(argv[3]);
  const int trials = std::atoi(argv[4]);
  const std::string terms = argc > 5 ? argv[5] : "wbkq";
  const double min_value_to_sd = argc > 6 ? std::atof(argv[6]) : RestNoiseOptions{}.min_value_to_sd;
  const double rate_hz = argc > 7 ? std::atof(argv[7]) : 10.0;
  const double prior_relative_sd = argc > 8 ? std::atof(argv[8]) : RestNoiseOptions{}.prior_relative_sd;
  const Site site = Site::At(52.2, 80.0);
  const Procedure proc = ProcedurePreset(proc_name, site.latitude_deg);
  struct Acc {
    double chi2 = 0, var_ratio = 0;
    long n = 0, nv = 0;
    // e'C⁻¹e/(P−1) with C from the fitted model: [0] correlated (nominal prior), [1] rests only;
    // [2], [3] the same over the axes where the rests determined a slow term (B or K).
    double chi2_fit[4] = {};
    long n_fit[4] = {};
    double fit_ratio[3] = {}, fit_z[3] = {}, fit_z2[3] = {};
    long fit_n[3] = {}, determined[3] = {};
    double used_ratio[3] = {};  // the figures the rests-only covariance uses, over the truth
  } acc[2];
  for (int t = 0; t < trials; ++t) {
    const std::uint64_t seed = 3000 + static_cast<std::uint64_t>(t);
    ImuPreset imu = MakeImuPreset(imu_name, seed);
    test::KeepNoiseTerms(&imu, terms);
    SimulationOptions so;
    so.seed = seed;
    so.rate_hz = rate_hz;
    so.dwell_s = dwell;
    const test::SimulatedSession sim = test::SimulateSession(imu, proc, site, so);
    const Recording& rec = sim.rec;
    const SimulationTruth& truth = sim.truth;
    const std::vector<StaticInterval> rests = AverageSessionWindows(rec, sim.session, 2.0);
    std::vector<PositionMean> means;
    for (const StaticInterval& r : rests) means.push_back(r.mean);
    const MeanCovariance mc = MeanCovarianceFromSpec(means, truth.imu);
    RestNoiseOptions o;
    o.use = PositionNoise::kRests;
    o.min_value_to_sd = min_value_to_sd;
    RestNoiseOptions oc;
    oc.min_value_to_sd = min_value_to_sd;
    oc.prior_relative_sd = prior_relative_sd;
    const bool have_white = terms.find('w') != std::string::npos;
    const RestNoiseResult fit = have_white ? FitRestNoise(rec, rests, ImuModel{}, o) : RestNoiseResult{};
    const RestNoiseResult fit_c = have_white ? FitRestNoise(rec, rests, imu.nominal, oc) : RestNoiseResult{};
    const MeanCovariance mc_c = MeanCovarianceFromNoise(means, fit_c), mc_r = MeanCovarianceFromNoise(means, fit);
    const int P = static_cast<int>(means.size());
    for (int si = 0; si < 2; ++si) {
      const Sensor s = si == 0 ? Sensor::kGyro : Sensor::kAccel;
      const TriadModel& tm = si == 0 ? truth.imu.gyro : truth.imu.accel;
      const Eigen::Vector3d sb = si == 0 ? truth.gyro_session_bias : truth.accel_session_bias;
      const Eigen::MatrixXd err = test::PositionMeanErrors(means, truth, site, s);
      if (mc.Has(s))
        for (int i = 0; i < 3; ++i) {
          const Eigen::MatrixXd C = mc.Of(s)[i].topLeftCorner(P - 1, P - 1);
          const Eigen::VectorXd e = err.row(i).head(P - 1).transpose();
          acc[si].chi2 += e.dot(C.llt().solve(e)) / (P - 1);
          ++acc[si].n;
          for (int k = 0; k < 2; ++k) {
            const MeanCovariance& m = k == 0 ? mc_c : mc_r;
            if (!m.Has(s)) continue;
            const Eigen::MatrixXd Cf = m.Of(s)[i].topLeftCorner(P - 1, P - 1);
            const double c2 = e.dot(Cf.llt().solve(e)) / (P - 1);
            acc[si].chi2_fit[k] += c2;
            ++acc[si].n_fit[k];
            const TriadNoiseModel& fm = (k == 0 ? fit_c : fit).Of(s);
            if (fm.source[1][i] == NoiseSource::kRests || fm.source[2][i] == NoiseSource::kRests ||
                fm.source[1][i] == NoiseSource::kRestsAndPrior || fm.source[2][i] == NoiseSource::kRestsAndPrior) {
              acc[si].chi2_fit[k + 2] += c2;
              ++acc[si].n_fit[k + 2];
            }
          }
          for (int p = 0; p < P; ++p) {
            acc[si].var_ratio += err(i, p) * err(i, p) / mc.Of(s)[i](p, p);
            ++acc[si].nv;
          }
        }
      if (!have_white) continue;
      const TriadNoiseModel& m = fit.Of(s);
      for (int i = 0; i < 3; ++i) {
        const ChannelNoiseFigures tr = NoiseInCounts(tm, i);
        const double f[3] = {m.fitted[i].white_noise_density, m.fitted[i].bias_instability, m.fitted[i].random_walk};
        const double sd[3] = {m.fitted_sd[i].white_noise_density, m.fitted_sd[i].bias_instability,
                              m.fitted_sd[i].random_walk};
        const double tv[3] = {tr.white_noise_density, tr.bias_instability, tr.random_walk};
        for (int j = 0; j < 3; ++j) {
          if (tv[j] > 0) acc[si].fit_ratio[j] += f[j] / tv[j];
          const double u[3] = {m.figures[i].white_noise_density, m.figures[i].bias_instability,
                               m.figures[i].random_walk};
          if (tv[j] > 0) acc[si].used_ratio[j] += u[j] / tv[j];
          if (std::isfinite(sd[j]) && sd[j] > 0) {
            const double z = (f[j] - tv[j]) / sd[j];
            acc[si].fit_z[j] += z;
            acc[si].fit_z2[j] += z * z;
          }
          ++acc[si].fit_n[j];
          acc[si].determined[j] += m.source[j][i] == NoiseSource::kRests;
        }
      }
    }
  }
  std::printf("%s %s dwell %g s, %d trials, terms %s, min_value_to_sd %g, prior_relative_sd %g, site 52.2 deg, %g Hz\n",
              imu_name.c_str(), proc_name.c_str(), dwell, trials, terms.c_str(), min_value_to_sd, prior_relative_sd,
              rate_hz);
  const char* words[3] = {"white", "bias instability", "random walk"};
  for (int si = 0; si < 2; ++si) {
    const Acc& a = acc[si];
    const double sd = std::sqrt(2.0 / (a.n * 1.0));  // of a mean chi²/dof ≈ 1 with ≥ 1 dof each (upper bound)
    std::printf("%-5s (a) model with the true figures: mean e'C^-1 e/(P-1) %.4f (sd <= %.4f), mean var ratio %.4f\n",
                si == 0 ? "gyro" : "accel", a.n ? a.chi2 / a.n : NAN, sd, a.nv ? a.var_ratio / a.nv : NAN);
    std::printf("      fitted model: mean e'C^-1 e/(P-1) correlated %.4f, rests %.4f; on the %ld axes whose bias "
                "instability or random walk the rests determined (or, correlated, combined with the prior): %.4f, %.4f\n",
                a.chi2_fit[0] / std::max(1L, a.n_fit[0]), a.chi2_fit[1] / std::max(1L, a.n_fit[1]), a.n_fit[3],
                a.chi2_fit[2] / std::max(1L, a.n_fit[2]), a.chi2_fit[3] / std::max(1L, a.n_fit[3]));
    for (int j = 0; j < 3; ++j)
      if (a.fit_n[j])
        std::printf("      (b) %-16s mean fit/truth %.4f  mean z %+.3f  rms z %.3f  determined %ld/%ld\n", words[j],
                    a.fit_ratio[j] / a.fit_n[j], a.fit_z[j] / a.fit_n[j], std::sqrt(a.fit_z2[j] / a.fit_n[j]),
                    a.determined[j], a.fit_n[j]);
    for (int j = 0; j < 3; ++j)
      if (a.fit_n[j])
        std::printf("      (c) %-16s mean used (rests only)/truth %.4f\n", words[j], a.used_ratio[j] / a.fit_n[j]);
  }
  return 0;
}
