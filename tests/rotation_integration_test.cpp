// Tests of the gyro calibration by rotation integration (rotation_integration.hpp),
// of `strapcal calibrate RECORDING...` and of `strapcal apply`.
#include "strapcal/rotation_integration.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <fstream>

#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/static_detector.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/units.hpp"
#include "multi_pose_sim.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

const std::string kXsensAcc = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_acc.mat";
const std::string kXsensGyro = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_gyro.mat";

using test::PoseSim;
using test::RandomPoses;

// The mems preset on `poses` random poses (tests/multi_pose_sim.hpp) at 45 deg, 100 m.
PoseSim SimulateMems(int poses, std::uint64_t seed) {
  return test::SimulatePoses("mems", poses, seed, Site::At(45, 100));
}

Eigen::Matrix3d MapOf(const TriadModel& m) {
  return (Eigen::Matrix3d::Identity() + m.misalignment).inverse() * m.scale_factor.cwiseInverse().asDiagonal();
}
Eigen::Matrix3d MapOf(const TriadCalibration& c) {
  const Eigen::Matrix3d E = c.misalignment.value_or(Eigen::Matrix3d::Zero());
  return (Eigen::Matrix3d::Identity() + E).inverse() * c.scale_factor.cwiseInverse().asDiagonal();
}

struct Fit {
  StaticDetection det;
  TriadCalibration accel, gyro;
};

Fit Calibrate(const Recording& rec, double g) {
  Fit f;
  StaticDetectorOptions o;
  o.init_s = 30;
  o.reference = g;
  f.det = DetectStatic(rec, o);
  std::vector<PositionMean> means;
  for (const auto& iv : f.det.intervals) means.push_back(iv.mean);
  NormOptions no;
  no.model = NormModel::kM9;
  f.accel = NormLM(Sensor::kAccel, means, g, EllipsoidPrior(Sensor::kAccel, means, g), no);
  f.gyro = RotationIntegrationGyro(rec, f.det.intervals, f.accel, {});
  return f;
}

TEST(RotationIntegration, RecoversTheGyroMapOfASimulatedMemsImu) {
  const PoseSim s = SimulateMems(30, 11);
  const Fit f = Calibrate(s.rec, s.truth.site.gravity_mps2);
  ASSERT_EQ(f.det.intervals.size(), 31u);
  // The estimate lives in the frame of the calibrated accelerometers, which a
  // norm fit knows up to a rotation Q: A_est = Q A_true, so compare
  // M_est with Q M_true = A_est A_true^-1 M_true.
  const Eigen::Matrix3d A_est = MapOf(f.accel), A_true = MapOf(s.truth.imu.accel);
  const Eigen::Matrix3d M_true = MapOf(s.truth.imu.gyro), M_est = MapOf(f.gyro);
  const Eigen::Matrix3d M_expect = A_est * A_true.inverse() * M_true;
  const double rel = (M_est - M_expect).cwiseAbs().maxCoeff() / M_true.diagonal().cwiseAbs().maxCoeff();
  std::printf("gyro map error (max entry / scale) %.3g; bias error %s counts; rms residual %.4g deg\n", rel,
              fmt::format("{}", fmt::join((f.gyro.bias - s.truth.imu.gyro.bias).eval(), ", ")).c_str(),
              std::sqrt([&] { double a = 0; for (auto& r : f.gyro.residuals) a += r.norm_after * r.norm_after; return a / f.gyro.residuals.size(); }()) / units::kDeg);
  EXPECT_LT(rel, 2e-3);  // 0.2 % of the scale: scale factors and misalignments to ~7 arcmin
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(f.gyro.scale_factor(i), s.truth.imu.gyro.scale_factor(i), 4 * f.gyro.scale_factor_sd(i) + 1e-3 * std::abs(s.truth.imu.gyro.scale_factor(i)));
    EXPECT_NEAR(f.gyro.bias(i), s.truth.imu.gyro.bias(i), 0.01 * std::abs(s.truth.imu.gyro.scale_factor(i)) * units::kDeg);
  }
  EXPECT_TRUE(f.gyro.converged());
  EXPECT_EQ(f.gyro.residuals.size(), 30u);
}

TEST(RotationIntegration, AnalyticJacobianMatchesTheCostDrop) {
  // The fit from a 5 % wrong start must come back to the same optimum.
  const PoseSim s = SimulateMems(20, 5);
  const Fit f = Calibrate(s.rec, s.truth.site.gravity_mps2);
  TriadModel start;
  start.scale_factor = f.gyro.scale_factor * 1.05;
  start.bias = f.gyro.bias;
  const TriadCalibration g2 = RotationIntegrationGyro(s.rec, f.det.intervals, f.accel, {}, &start);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(g2.scale_factor(i), f.gyro.scale_factor(i), 1e-6 * std::abs(f.gyro.scale_factor(i)));
}

// The residuals "before" are those of the starting map (the prior here, 5 %
// off in scale), integrated independently with IntegrateRotation between the
// rests with the rest-interpolated bias: not those of a later iterate.
TEST(RotationIntegration, ResidualsBeforeTheFitAreThoseOfTheStartingMap) {
  const PoseSim s = SimulateMems(12, 7);
  const Fit f = Calibrate(s.rec, s.truth.site.gravity_mps2);
  TriadModel start;
  start.scale_factor = f.gyro.scale_factor * 1.05;
  start.bias = f.gyro.bias;
  const TriadCalibration g2 = RotationIntegrationGyro(s.rec, f.det.intervals, f.accel, {}, &start);
  const Eigen::Matrix3d M0 = MapOf(start);
  const auto& iv = f.det.intervals;
  ASSERT_EQ(g2.residuals.size(), iv.size() - 1);
  for (std::size_t k = 0; k + 1 < iv.size(); ++k) {
    const Eigen::Matrix3d R =
        IntegrateRotation(s.rec, iv[k].i1 - 1, iv[k + 1].i0, M0, iv[k].mean.gyro, iv[k + 1].mean.gyro);
    const Eigen::Vector3d v0 = CalibratedInput(f.accel, iv[k].mean.accel).normalized();
    const Eigen::Vector3d v1 = CalibratedInput(f.accel, iv[k + 1].mean.accel).normalized();
    const double before = (R.transpose() * v0 - v1).norm();
    EXPECT_NEAR(g2.residuals[k].norm_before, before, 1e-9 * before) << g2.residuals[k].label;
    EXPECT_GT(g2.residuals[k].norm_before, g2.residuals[k].norm_after) << g2.residuals[k].label;
  }
}

TEST(RotationIntegration, RefusesTooFewTransitions) {
  const PoseSim s = SimulateMems(12, 3);
  Fit f = Calibrate(s.rec, s.truth.site.gravity_mps2);
  std::vector<StaticInterval> few(f.det.intervals.begin(), f.det.intervals.begin() + 5);
  try {
    RotationIntegrationGyro(s.rec, few, f.accel, {});
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "gyro rotation integration: 5 static intervals give 4 transitions; need at least 9 "
                                     "(option min_transitions)");
  }
}

// The Xsens figures: accel norm error over the intervals, gyro gravity-direction residual.
TEST(RotationIntegration, XsensBeatsImuTkOnAccelNormAndGyroResidual) {
  const Recording rec = ReadRecording({kXsensAcc, kXsensGyro}, {});
  const double g = 9.81744;
  StaticDetectorOptions o;
  o.init_s = 50;
  o.reference = g;
  const StaticDetection d = DetectStatic(rec, o);
  std::vector<PositionMean> means;
  for (const auto& iv : d.intervals) means.push_back(iv.mean);
  NormOptions no;
  no.model = NormModel::kM9;
  const TriadCalibration acc = NormLM(Sensor::kAccel, means, g, EllipsoidPrior(Sensor::kAccel, means, g), no);
  // RMS over intervals of | |calibrated whole-interval mean| - g |.
  double s2 = 0;
  for (const auto& m : means) s2 += std::pow(CalibratedInput(acc, m.accel).norm() - g, 2);
  const double accel_rms = std::sqrt(s2 / means.size());
  const TriadCalibration gy = RotationIntegrationGyro(rec, d.intervals, acc, {});
  double r2 = 0;
  for (const auto& r : gy.residuals) r2 += r.norm_after * r.norm_after;
  const double gyro_rms_deg = std::sqrt(r2 / gy.residuals.size()) / units::kDeg;
  std::printf("xsens: %zu intervals, accel rms norm error %.6f m/s^2 (imu_tk 0.001122), gyro rms residual %.4f deg "
              "over %zu transitions (imu_tk ~0.5); K_g = %s, B_g = %s\n",
              means.size(), accel_rms, gyro_rms_deg, gy.residuals.size(),
              fmt::format("{:.2f}", fmt::join(gy.scale_factor, ", ")).c_str(),
              fmt::format("{:.2f}", fmt::join(gy.bias, ", ")).c_str());
  EXPECT_GE(means.size(), 38u);
  EXPECT_LE(accel_rms, 0.001122);
  EXPECT_LE(gyro_rms_deg, 0.5);
  // imu_tk's inverse scale factors 4777.96 4764.21 4773.66 counts per rad/s.
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(std::abs(gy.scale_factor(i)), 4772, 30);
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {

TEST(CalibrateRecording, CalibratesASimulatedMemsCsvWithLatitudeAndHeight) {
  const std::string d = test::TempDir("calrec_sim_csv");
  SimulationOptions o;
  o.seed = 21;
  o.rate_hz = 100;
  o.slew_rate_deg_s = 60;
  o.min_slew_s = 3;
  o.placement_error_deg = 1.0;
  SimulationTruth truth;
  SimulateToDirectory(MakeImuPreset("mems", 21), RandomPoses(24, 21), Site::At(45, 100), o, d, &truth);
  // imu.csv given as a recording file (not the session directory): detect + norm-lm + rotation integration.
  const auto r = test::RunCli(fmt::format("calibrate {0}/imu.csv --method norm-lm --latitude 45 --height 100 --out "
                                          "{0}/result.json --quiet", d));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const CalibrationResult c = LoadCalibration(d + "/result.json");
  ASSERT_TRUE(c.gyro && c.accel);
  EXPECT_NEAR(c.site.gravity_mps2, truth.site.gravity_mps2, 1e-9);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(c.gyro->scale_factor(i), truth.imu.gyro.scale_factor(i), 2e-3 * std::abs(truth.imu.gyro.scale_factor(i)));
    EXPECT_NEAR(c.accel->scale_factor(i), TriangularEquivalent(truth.imu.accel).scale_factor(i),
                1e-3 * std::abs(truth.imu.accel.scale_factor(i)));
  }
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {

// 30 random hand-set poses (imu_tk's procedure, a 40 s first rest), the gyro
// column delayed by `lag_samples` whole samples: the gyro at t shows the rate
// of t - lag.
PoseSim SimulateMultiPose(const std::string& imu, std::uint64_t seed, int lag_samples) {
  return test::SimulatePoses(imu, 30, seed, Site::At(45, 100), lag_samples);
}

CalibrateOptions AtTheSimulatedSite() {
  CalibrateOptions o;
  o.latitude_deg = 45;
  o.height_m = 100;
  return o;
}

// The time offset of the gyro channel (issue 12): on simulated poses with the
// gyro 0 and 20 ms behind, its estimate is within SigmaBound of its reported
// sigma of the truth, over 5 seeds.
TEST(RotationIntegration, EstimatesTheGyroLagOfSimulatedPosesWithinItsSigma) {
  const double bound = test::SigmaBound(10);
  int n = 0;
  for (std::uint64_t seed : {1, 2, 3, 4, 5})
    for (int lag : {0, 2}) {
      const PoseSim s = SimulateMultiPose("mems", seed, lag);
      const CalibrationResult r = Calibrate(s.rec, AtTheSimulatedSite());
      ASSERT_TRUE(r.gyro && r.gyro->converged()) << r.message;
      ASSERT_TRUE(r.gyro->time_offset_s && r.gyro->time_offset_sd_s);
      const double truth = 0.01 * lag, est = *r.gyro->time_offset_s, sd = *r.gyro->time_offset_sd_s;
      std::printf("seed %d lag %.3f s: estimate %.5f +- %.5f s (%.2f sigma)\n", static_cast<int>(seed), truth, est, sd,
                  (est - truth) / sd);
      EXPECT_LE(std::abs(est - truth), bound * sd) << "seed " << seed << " lag " << lag;
      ++n;
    }
  EXPECT_EQ(n, 10);
}

// G as the calibration can know it: in the frame of its calibrated
// accelerometers, f_cal = Q f_true with Q = A_est A_true⁻¹ (a norm fit knows
// the accelerometer frame up to a rotation), and the gyro map in that frame too
// (RecoversTheGyroMapOfASimulatedMemsImu): Q (I + E)⁻¹ G Q⁻¹ (rad/s)/(m/s^2).
Eigen::Matrix3d GSensitivityInTheCalibratedFrame(const CalibrationResult& r, const SimulationTruth& truth) {
  const TriadModel& tg = truth.imu.gyro;
  const Eigen::Matrix3d Q = MapOf(*r.accel) * MapOf(truth.imu.accel).inverse();
  return Q * (Eigen::Matrix3d::Identity() + tg.misalignment).inverse() * tg.g_sensitivity * Q.inverse();
}

// Gyro g-sensitivity on many poses (issue 12): a consumer IMU (0.1 (deg/s)/g)
// has it chosen on every seed (F test and hold-out), with the Earth rate's
// vertical part removed at the known latitude (docs/theory.md §9.6). Its
// accuracy is the next test's.
TEST(RotationIntegration, ChoosesTheGyroGSensitivityOfSimulatedPosesOnEverySeed) {
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const PoseSim s = SimulateMultiPose("consumer", seed, 0);
    const CalibrationResult r = Calibrate(s.rec, AtTheSimulatedSite());
    ASSERT_TRUE(r.gyro && r.gyro->converged()) << r.message;
    EXPECT_TRUE(r.gyro->g_sensitivity && r.gyro->g_sensitivity_sd)
        << "seed " << seed << ": " << fmt::format("{}", fmt::join(r.gyro->model_notes, "; "));
  }
}

// Every entry of G, and the bias at zero specific force b0 that replaces the
// gyro bias, within SigmaBound of their reported sigma of the truth over 5
// seeds; the covariance's B entries are b0's. Before the Earth rate was taken
// out of G (its vertical part is a diagonal (Ω sin L/g) I), G's diagonal was
// 0.3-3.8 sigma high on every seed (docs/theory.md §9.6).
TEST(RotationIntegration, RecoversTheGyroGSensitivityOfSimulatedPosesWithinItsSigma) {
  const double bound = test::SigmaBound(5 * 12);
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const PoseSim s = SimulateMultiPose("consumer", seed, 0);
    const CalibrationResult r = Calibrate(s.rec, AtTheSimulatedSite());
    ASSERT_TRUE(r.gyro && r.gyro->converged() && r.accel) << r.message;
    ASSERT_TRUE(r.gyro->g_sensitivity && r.gyro->g_sensitivity_sd);
    const Eigen::Matrix3d truth = GSensitivityInTheCalibratedFrame(r, s.truth);
    std::string z;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const double est = (*r.gyro->g_sensitivity)(i, j), sd = (*r.gyro->g_sensitivity_sd)(i, j);
        z += fmt::format(" {:.2f}", (est - truth(i, j)) / sd);
        EXPECT_LE(std::abs(est - truth(i, j)), bound * sd)
            << fmt::format("seed {} G[{}][{}]: {:.4g} against {:.4g}, sd {:.3g}", seed, i, j, est, truth(i, j), sd);
      }
    const Eigen::Vector3d b0_z = (r.gyro->bias - s.truth.gyro_session_bias).cwiseQuotient(r.gyro->bias_sd);
    std::printf("seed %d: G error / sigma (rows)%s; b0 error / sigma %s\n", static_cast<int>(seed), z.c_str(),
                fmt::format("{:.2f}", fmt::join(b0_z, " ")).c_str());
    for (int i = 0; i < 3; ++i) {
      EXPECT_LE(std::abs(b0_z(i)), bound) << "seed " << seed << " b0[" << i << "]";
      const Eigen::Index k = 3 + i;  // B_x, B_y, B_z
      ASSERT_EQ(r.gyro->parameter_names[k], std::string("B_") + "xyz"[i]);
      EXPECT_DOUBLE_EQ(r.gyro->covariance(k, k), r.gyro->bias_sd(i) * r.gyro->bias_sd(i));
      for (Eigen::Index m = 0; m < r.gyro->covariance.rows(); ++m)
        if (m != k) EXPECT_EQ(r.gyro->covariance(k, m), 0.0) << "seed " << seed << " B_" << "xyz"[i] << " with " << m;
    }
  }
}

// G's reported σ by Monte Carlo (issue 21): over many seeds of the consumer
// preset on the 6 s poses, with its datasheet as the prior, mean z² =
// ((estimate − truth)/σ)² over the 9 entries of G is 1 when σ is honest. Its
// standard error comes from the scatter of the per-seed sums of z² (the entries
// of one seed may be correlated), floored at √(2·9) per seed, the value for
// independent entries, so that a correlation can only widen the bound; nσ for
// the two checks (mean z² and the count of seeds with G chosen). `make test`:
// 20 seeds (a few seconds); `make test-long`: STRAPCAL_MC_TRIALS, at most 500
// (a seed is a whole calibration, about 0.1 s). Measured over 300 seeds: rms z
// 0.986. Without the horizontal Earth rate's variance in the rests' weights
// (`gs-earth-variance-dropped`) it is 1.018: the fit's scatter inflation
// max(1, χ²/dof) makes up most of the weights' shortfall, so that mutant is
// killed by the χ² of the next test. Without a prior the rests' standard errors
// leave out the bias instability, and rms z is 1.065 (docs/testing.md, known gaps).
TEST(RotationIntegration, GSensitivitySigmaMatchesTheScatterOverManySeeds) {
  const int trials = std::min(test::McTrials(20), 500);
  const double bound = test::SigmaBound(2);
  std::vector<double> sums;  // Σ z² over the 9 entries, per seed with G chosen
  for (int t = 0; t < trials; ++t) {
    const std::uint64_t seed = 1000 + static_cast<std::uint64_t>(t);
    const PoseSim s = SimulateMultiPose("consumer", seed, 0);
    const ImuPreset preset = MakeImuPreset("consumer", seed);
    const Prior prior{preset.nominal.gyro, preset.nominal.accel, "datasheet"};
    const CalibrationResult r = Calibrate(s.rec, AtTheSimulatedSite(), prior);
    ASSERT_TRUE(r.gyro && r.gyro->converged() && r.accel) << "seed " << seed << ": " << r.message;
    if (!r.gyro->g_sensitivity || !r.gyro->g_sensitivity_sd) continue;
    const Eigen::Matrix3d truth = GSensitivityInTheCalibratedFrame(r, s.truth);
    const Eigen::Matrix3d z = (*r.gyro->g_sensitivity - truth).cwiseQuotient(*r.gyro->g_sensitivity_sd);
    sums.push_back(z.squaredNorm());
  }
  const double n = static_cast<double>(sums.size());
  // G is chosen on every seed of the test above; here it may be missed on a few.
  EXPECT_GE(n, 0.9 * trials) << "G chosen on " << sums.size() << " of " << trials << " seeds";
  ASSERT_GE(sums.size(), 10u);
  double mean = 0, var = 0;
  for (double x : sums) mean += x / n;
  for (double x : sums) var += (x - mean) * (x - mean) / (n - 1);
  const double se = std::sqrt(std::max(var, 2.0 * 9.0) / n) / 9.0;  // of mean z²
  std::printf("G over %d seeds: rms z %.3f (mean z^2 %.3f +- %.3f; per-seed sd of sum z^2 %.2f, %.2f if independent)\n",
              static_cast<int>(n), std::sqrt(mean / 9.0), mean / 9.0, se, std::sqrt(var), std::sqrt(18.0));
  EXPECT_LE(std::abs(mean / 9.0 - 1.0), bound * se)
      << "rms z " << std::sqrt(mean / 9.0) << " over " << n << " seeds: G's reported sigma is not its scatter";
}

// The fit of G on hand-made rests whose noise is known exactly (issue 21): 30
// rests at uniformly random attitudes (test::RandomRotation), f = g·up in the
// body, each gyro mean b0 + G f + the Earth rate Ω (sin L up + cos L north) in
// the body + white noise of a given standard error (the rest's gyro_sem), an
// exact accelerometer calibration and gyro map (identity), latitude known. The
// Earth rate is built from the attitude by hand, not by the code under test.
// Then the weights are the variances of the means, so
//   - χ² of the fit with G over its dof is 1 on average: mean over the draws
//     within nσ of 1, σ = √(2/dof)/√draws (the heading part of the Earth rate
//     is bounded, lighter-tailed than Gaussian: a conservative σ);
//   - z = (G − truth)/σ: σ is the fit's, inflated by max(1, χ²ᵢ/(n − 4)) per
//     gyro axis, so E[z²] = E[1/max(1, X/ν)], X ~ χ²_ν, ν = n − 4: exactly
//     P(X ≤ ν) + ν/(ν − 2) P(χ²_(ν−2) > ν); mean z² within nσ of it, σ from the
//     scatter of the per-draw sums over the 9 entries, floored at √(2·9).
// The standard error is set so that the heading part of the Earth rate is
// about half the variance of a mean (6 s poses of a consumer gyro: a fifth):
// without it in the weights (`gs-earth-variance-dropped`) χ²/dof is about 2.
TEST(RotationIntegration, GSensitivityChi2AndSigmaMatchTheirTheoryOnHandMadeRests) {
  const int draws = test::McTrials(400), n = 30;
  const double bound = test::SigmaBound(2);
  const double W = 7.2921150e-5, lat = 45.0, g = 9.81, sinl = std::sin(lat * M_PI / 180), cosl = std::cos(lat * M_PI / 180);
  const double sem = 0.5 * W * cosl;  // (rad/s): the heading part's variance averages W² cos²L / 3 per axis
  Eigen::Matrix3d G;                  // (rad/s)/(m/s^2): 0.1 (deg/s)/g per entry, of either sign
  G << 1, -1, 0.5, -0.5, 1, 1, 0.7, -1, -1;
  G *= 0.1 * M_PI / 180 / 9.80665;
  const Eigen::Vector3d b0(2e-3, -1e-3, 5e-4);
  TriadCalibration accel;  // exact: f = the accelerometer means
  accel.sensor = Sensor::kAccel;
  accel.scale_factor = Eigen::Vector3d::Ones();
  GSensitivityEarth earth;  // gyro map exact (identity: counts are rad/s)
  earth.earth_rate_radps = W;
  earth.gravity_mps2 = g;
  earth.latitude_deg = lat;
  const int nu = n - 4;
  const double expected_z2 = (1 - Chi2PValue(nu, nu)) + nu / (nu - 2.0) * Chi2PValue(nu, nu - 2);
  Rng rng(2101);
  double chi2_sum = 0;
  int dof = 0;
  std::vector<double> sums;
  for (int d = 0; d < draws; ++d) {
    std::vector<StaticInterval> rests(n);
    for (int k = 0; k < n; ++k) {
      const Eigen::Matrix3d c_b_n = test::RandomRotation(rng);  // body to ENU
      const Eigen::Vector3d up = c_b_n.transpose() * Eigen::Vector3d(0, 0, 1);
      const Eigen::Vector3d north = c_b_n.transpose() * Eigen::Vector3d(0, 1, 0);
      const Eigen::Vector3d f = g * up;
      PositionMean& m = rests[k].mean;
      m.start_s = 10.0 * k;
      m.end_s = m.start_s + 6;
      m.accel = f;
      m.gyro = b0 + G * f + W * (sinl * up + cosl * north) + sem * test::GaussianVector(rng);
      m.gyro_sem = Eigen::Vector3d::Constant(sem);
    }
    const GSensitivityFit fit = GyroGSensitivityFromRests(rests, accel, &earth);
    ASSERT_TRUE(fit.g_si && fit.g_si_sd);
    chi2_sum += fit.chi2_with;
    dof = fit.dof_with;
    sums.push_back((*fit.g_si - G).cwiseQuotient(*fit.g_si_sd).squaredNorm());
  }
  ASSERT_EQ(dof, 3 * nu);
  const double chi2_mean = chi2_sum / draws / dof, chi2_se = std::sqrt(2.0 / dof / draws);
  double mean = 0, var = 0;
  for (double x : sums) mean += x / draws;
  for (double x : sums) var += (x - mean) * (x - mean) / (draws - 1);
  const double z2 = mean / 9, z2_se = std::sqrt(std::max(var, 18.0) / draws) / 9;
  std::printf("G on hand-made rests, %d draws: chi2/dof %.3f +- %.3f (1); mean z^2 %.3f +- %.3f (expected %.3f), "
              "rms z %.3f\n", draws, chi2_mean, chi2_se, z2, z2_se, expected_z2, std::sqrt(z2));
  EXPECT_LE(std::abs(chi2_mean - 1), bound * chi2_se) << "the rests' weights are not the variances of their means";
  EXPECT_LE(std::abs(z2 - expected_z2), bound * z2_se) << "G's reported sigma is not its scatter";
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {

// Each transition is integrated on its own thread's share and writes only its
// own rows, so any number of threads gives the single-thread fit bit for bit:
// on the Xsens pair (37 motions, ~35,000 steps), with the interpolated and the
// fitted bias, g-sensitivity through the motions, and whole-turn rows.
TEST(RotationIntegration, GivesTheSameFitWithAnyNumberOfThreads) {
  const Recording rec = ReadRecording({kXsensAcc, kXsensGyro}, {});
  const double g = 9.81744;
  StaticDetectorOptions o;
  o.init_s = 50;
  o.reference = g;
  const StaticDetection d = DetectStatic(rec, o);
  std::vector<PositionMean> means;
  for (const auto& iv : d.intervals) means.push_back(iv.mean);
  NormOptions no;
  no.model = NormModel::kM9;
  const TriadCalibration acc = NormLM(Sensor::kAccel, means, g, EllipsoidPrior(Sensor::kAccel, means, g), no);
  for (int variant = 0; variant < 3; ++variant) {
    RotationIntegrationOptions ro;
    if (variant == 1) {
      ro.bias = GyroBiasMode::kFit;
      ro.g_sensitivity_counts = Eigen::Matrix3d::Constant(0.3);
    }
    if (variant == 2) {
      // Whole-turn rows on two transitions (not real turns here: only the arithmetic is compared).
      ro.whole_turns.assign(d.intervals.size() - 1, 0);
      ro.whole_turns[3] = ro.whole_turns[10] = 1;
    }
    ro.threads = 1;
    const TriadCalibration one = RotationIntegrationGyro(rec, d.intervals, acc, ro);
    for (unsigned threads : {2u, 3u, 8u}) {
      SCOPED_TRACE(fmt::format("variant {}, {} threads", variant, threads));
      ro.threads = threads;
      const TriadCalibration many = RotationIntegrationGyro(rec, d.intervals, acc, ro);
      EXPECT_EQ(many.status, one.status);
      EXPECT_EQ(many.iterations, one.iterations);
      EXPECT_EQ(many.termination, one.termination);
      for (int i = 0; i < 3; ++i) {
        EXPECT_EQ(many.scale_factor(i), one.scale_factor(i));
        EXPECT_EQ(many.bias(i), one.bias(i));
        EXPECT_EQ(many.scale_factor_sd(i), one.scale_factor_sd(i));
      }
      EXPECT_EQ(*many.misalignment, *one.misalignment);
      EXPECT_EQ(many.covariance, one.covariance);
      EXPECT_EQ(many.time_offset_s, one.time_offset_s);
      ASSERT_EQ(many.residuals.size(), one.residuals.size());
      for (std::size_t k = 0; k < one.residuals.size(); ++k) EXPECT_EQ(many.residuals[k].norm_after, one.residuals[k].norm_after);
      ASSERT_EQ(many.turns.size(), one.turns.size());
      for (std::size_t k = 0; k < one.turns.size(); ++k) {
        EXPECT_EQ(many.turns[k].angle_rad, one.turns[k].angle_rad);
        EXPECT_EQ(many.turns[k].angle_sd_rad, one.turns[k].angle_sd_rad);
      }
    }
    if (variant == 2) EXPECT_EQ(one.turns.size(), 2u);
  }
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {
// A FOG has no g-sensitivity, but the vertical Earth rate (Ω sin L along f/|f|)
// is exactly a diagonal G to its rests' gyro means: chosen with the Earth rate
// removed at the known latitude (docs/theory.md §9.6), G is not used on any
// seed (issue 12). The consumer IMU's is still chosen (the test above).
TEST(RotationIntegration, DoesNotChooseAGSensitivityOfAFogFromTheEarthRate) {
  for (std::uint64_t seed : {1, 2, 3}) {
    const PoseSim s = SimulateMultiPose("paper-fog", seed, 0);
    ASSERT_TRUE(s.truth.imu.gyro.g_sensitivity.isZero());
    const ImuPreset preset = MakeImuPreset("paper-fog", seed);
    const Prior prior{preset.nominal.gyro, preset.nominal.accel, "datasheet"};  // a FOG's counts need its scale
    const CalibrationResult r = Calibrate(s.rec, AtTheSimulatedSite(), prior);
    ASSERT_TRUE(r.gyro && r.gyro->converged()) << r.message;
    EXPECT_FALSE(r.gyro->g_sensitivity) << "seed " << seed << ": " << fmt::format("{}", fmt::join(r.gyro->model_notes, "; "));
  }
}
}  // namespace
}  // namespace strapcal


