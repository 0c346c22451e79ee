// Tests of a calibration applied to a recording (ApplyCalibration,
// calibration_result.hpp; `strapcal apply`, docs/apply.md): the result file
// read back holds every term it was written with, and the applied output
// matches the simulated truth.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fmt/format.h>
#include <map>

#include "strapcal/atomic_file.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "simulated_session.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

using Sim = test::SimulatedSession;

Sim SimulateFerraris(const std::string& imu, std::uint64_t seed) {
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = 100;
  return test::SimulateSession(MakeImuPreset(imu, seed), ProcedurePreset("ferraris", 45), Site::At(45, 100), o);
}

CalibrationResult CalibrateFerraris(const Sim& s, const std::string& imu, std::uint64_t seed) {
  CalibrateOptions o;
  o.procedure = RecordedProcedure::kFerraris;
  o.latitude_deg = 45;
  o.height_m = 100;
  const ImuPreset preset = MakeImuPreset(imu, seed);
  return Calibrate(s.rec, o, Prior{preset.nominal.gyro, preset.nominal.accel, imu + " datasheet"});
}

TEST(CalibrationResultJson, ReadsBackGSensitivityTurnsAndProcedure) {
  const Sim s = SimulateFerraris("consumer", 1);
  const CalibrationResult r = CalibrateFerraris(s, "consumer", 1);
  ASSERT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
  ASSERT_TRUE(r.gyro && r.gyro->g_sensitivity && r.gyro->g_sensitivity_sd && r.procedure);
  ASSERT_EQ(r.gyro->turns.size(), 3u);
  const CalibrationResult b = CalibrationFromJson(ToJson(r), "result.json");
  ASSERT_TRUE(b.gyro && b.gyro->g_sensitivity && b.gyro->g_sensitivity_sd && b.procedure);
  EXPECT_EQ(ToJson(b), ToJson(r));  // every field, to the digits written
  EXPECT_TRUE(b.gyro->g_sensitivity->isApprox(*r.gyro->g_sensitivity, 1e-12));
  EXPECT_EQ(b.procedure->name, "ferraris");
  EXPECT_EQ(b.gyro->turns[1].label, r.gyro->turns[1].label);
  EXPECT_NEAR(b.gyro->turns[1].angle_rad, r.gyro->turns[1].angle_rad, 1e-12);
}

TEST(CalibrationResultJson, RefusesAGSensitivityOfOneRadPerSecondPerMetrePerSecondSquared) {
  const Sim s = SimulateFerraris("consumer", 2);
  CalibrationResult r = CalibrateFerraris(s, "consumer", 2);
  ASSERT_TRUE(r.gyro && r.gyro->g_sensitivity);
  (*r.gyro->g_sensitivity)(1, 2) = 1.5;
  try {
    CalibrationFromJson(ToJson(r), "result.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("result.json: field \"gyro.g_sensitivity_radps_per_mps2[1][2]\": 1.5 "
                                         "((rad/s)/(m/s^2)); expected a magnitude below 1"),
              std::string::npos)
        << e.what();
  }
}

// A consumer IMU (0.1 (deg/s)/g): over each rest, the applied gyro rate
// matches the true rate (Earth rate in the body frame) within 4 sigma of what
// the noise and the calibration's own sigma allow; without the g-sensitivity
// term the error G f is far outside.
TEST(ApplyCalibration, RemovesTheGyroGSensitivityOfASimulatedConsumerImu) {
  int checks = 0, outside_with = 0, outside_without = 0;
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const Sim s = SimulateFerraris("consumer", seed);
    const CalibrationResult r0 = CalibrateFerraris(s, "consumer", seed);
    ASSERT_EQ(r0.status, CalibrationStatus::kConverged) << r0.message;
    const CalibrationResult r = CalibrationFromJson(ToJson(r0), "result.json");  // what the file carries
    ASSERT_TRUE(r.gyro && r.accel && r.gyro->g_sensitivity) << "the g-sensitivity was not chosen, seed " << seed;
    TriadCalibration without = *r.gyro;
    without.g_sensitivity.reset();
    const ImuPreset imu = MakeImuPreset("consumer", seed);
    const TriadModel& tg = s.truth.imu.gyro;
    std::map<std::string, Eigen::Matrix3d> attitude;
    for (std::size_t k = 0; k < s.truth.labels.size(); ++k) attitude[s.truth.labels[k]] = s.truth.c_b_n_true[k];
    for (const SessionPosition& p : s.session.positions) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum0 = Eigen::Vector3d::Zero(), fsum = Eigen::Vector3d::Zero();
      std::size_t n = 0;
      for (std::size_t i = 0; i < s.rec.size(); ++i) {
        if (s.rec.t[i] < p.start_s + 0.5 || s.rec.t[i] > p.end_s - 0.5) continue;
        Eigen::Vector3d w, f, w0, f0;
        ApplyCalibration(&*r.gyro, &*r.accel, s.rec.gyro[i], s.rec.accel[i], &w, &f);
        ApplyCalibration(&without, &*r.accel, s.rec.gyro[i], s.rec.accel[i], &w0, &f0);
        sum += w, sum0 += w0, fsum += f, ++n;
      }
      ASSERT_GT(n, 100u) << p.label;
      const Eigen::Vector3d truth = attitude.at(p.label).transpose() * s.truth.site.EarthRateEnu();
      const Eigen::Vector3d f = fsum / static_cast<double>(n);
      for (int i = 0; i < 3; ++i) {
        // White noise over the rest, the bias instability (a rest's bias against the session's),
        // and the file's own 1-sigma of B and of G f (rad/s).
        const double white = tg.white_noise_density(i) / std::sqrt(static_cast<double>(n) * 0.01);
        const double bias_sd = r.gyro->bias_sd(i) / std::abs(r.gyro->scale_factor(i));
        double g_sd2 = 0;
        for (int j = 0; j < 3; ++j) g_sd2 += std::pow((*r.gyro->g_sensitivity_sd)(i, j) * f(j), 2);
        const double sd = std::sqrt(white * white + std::pow(imu.nominal.gyro.bias_instability(i), 2) +
                                    bias_sd * bias_sd + g_sd2);
        ++checks;
        const double e = sum(i) / static_cast<double>(n) - truth(i);
        const double e0 = sum0(i) / static_cast<double>(n) - truth(i);
        if (std::abs(e) > 4 * sd) {
          ++outside_with;
          ADD_FAILURE() << fmt::format("seed {} rest {} axis {}: applied rate {:.3g} rad/s off truth, {:.2f} sigma", seed,
                                       p.label, i, e, e / sd);
        }
        outside_without += std::abs(e0) > 4 * sd;
      }
    }
  }
  std::printf("%d rest-axis checks: %d outside 4 sigma with the g-sensitivity applied, %d without it\n", checks,
              outside_with, outside_without);
  EXPECT_EQ(outside_with, 0);
  EXPECT_GT(outside_without, checks / 2);
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {

// imu_tk's interval rule, written again here so that the check does not share
// strapcal's detector: the base level is the norm of the per-axis variance of
// the first 50 s of the raw accelerometer; a rest is where the same norm over
// a window of 101 samples stays below 6 times the base, at least 100 samples.
std::vector<std::pair<std::size_t, std::size_t>> ImuTkIntervals(const Recording& rec) {
  const std::size_t n = rec.size(), h = 50;
  auto var_norm = [&](std::size_t a, std::size_t b) {  // samples [a, b]
    Eigen::Vector3d s = Eigen::Vector3d::Zero(), s2 = Eigen::Vector3d::Zero();
    for (std::size_t i = a; i <= b; ++i) s += rec.accel[i], s2 += rec.accel[i].cwiseAbs2();
    const double m = static_cast<double>(b - a + 1);
    return ((s2 - s.cwiseAbs2() / m) / (m - 1)).norm();
  };
  std::size_t init_end = 0;
  while (init_end + 1 < n && rec.t[init_end + 1] < rec.t[0] + 50) ++init_end;
  const double th = 6 * var_norm(0, init_end);
  std::vector<std::pair<std::size_t, std::size_t>> out;
  bool inside = false;
  std::size_t start = 0;
  for (std::size_t i = h; i + h < n; ++i) {
    const bool still = var_norm(i - h, i + h) < th;
    if (still && !inside) start = i, inside = true;
    if (!still && inside) {
      inside = false;
      if (i - start >= 100) out.emplace_back(start, i - 1);
    }
  }
  if (inside && n - h - start >= 100) out.emplace_back(start, n - h - 1);
  return out;
}

struct AppliedCheck {
  std::size_t intervals = 0;
  std::vector<double> motion_deg;  // per motion: gravity-direction residual (deg)
  std::vector<double> accel_err;   // per interval: |mean f| - g (m/s^2)
  double accel_rms = 0;            // rms over the intervals of | |mean f| - g | (m/s^2)
  static double Rms(const std::vector<double>& x, std::size_t from, std::size_t to) {
    double s = 0;
    for (std::size_t k = from; k < to; ++k) s += x[k] * x[k];
    return std::sqrt(s / static_cast<double>(to - from));
  }
  double Rms(std::size_t from, std::size_t to) const { return Rms(motion_deg, from, to); }
};

// The calibration file applied (ApplyCalibration) and checked as imu_tk
// checks itself: each motion integrated with the applied rate (midpoint,
// exact exponential), the gravity direction after it against the one before.
AppliedCheck CheckApplied(const Recording& raw, const CalibrationResult& file, double g) {
  std::vector<Eigen::Vector3d> w(raw.size()), f(raw.size());
  for (std::size_t i = 0; i < raw.size(); ++i)
    ApplyCalibration(&*file.gyro, &*file.accel, raw.gyro[i], raw.accel[i], &w[i], &f[i]);
  const auto iv = ImuTkIntervals(raw);
  AppliedCheck c;
  c.intervals = iv.size();
  std::vector<Eigen::Vector3d> mean;
  double s2 = 0;
  for (const auto& [a, b] : iv) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (std::size_t i = a; i <= b; ++i) m += f[i];
    mean.push_back(m / static_cast<double>(b - a + 1));
    s2 += std::pow(mean.back().norm() - g, 2);
    c.accel_err.push_back(mean.back().norm() - g);
  }
  c.accel_rms = std::sqrt(s2 / static_cast<double>(iv.size()));
  for (std::size_t k = 0; k + 1 < iv.size(); ++k) {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    for (std::size_t j = iv[k].second; j < iv[k + 1].first; ++j) {
      const Eigen::Vector3d phi = 0.5 * (w[j] + w[j + 1]) * (raw.t[j + 1] - raw.t[j]);
      if (phi.norm() > 0) R = R * Eigen::AngleAxisd(phi.norm(), phi.normalized()).toRotationMatrix();
    }
    const double c0 = (R.transpose() * mean[k].normalized()).dot(mean[k + 1].normalized());
    c.motion_deg.push_back(std::acos(std::clamp(c0, -1.0, 1.0)) / units::kDeg);
  }
  return c;
}

// Issue 17's applied check on the imu_tk Xsens pair: the file, applied, keeps
// the accuracy the fit reports for it (applied_residual_rms_rad), and it is
// no worse than before these terms (0.485 deg over 37 motions, 0.00101 m/s^2;
// measured 0.140 deg, 0.001001 m/s^2: the accelerometer figure is the rests'
// bias instability, not a missing term, docs/rotation_integration.md).
// The terms are chosen on the first half of the rests; the second half's
// motions are reported apart.
TEST(ApplyCalibration, XsensFileKeepsItsAccuracyOnImuTksOwnCheck) {
  const std::string dir = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/";
  const Recording raw = ReadRecording({dir + "xsens_acc.mat", dir + "xsens_gyro.mat"}, {});
  const double g = 9.81744;
  CalibrateOptions o;
  o.gravity_mps2 = g;
  const CalibrationResult r = Calibrate(raw, o);
  ASSERT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
  const std::string file = test::TempDir("apply_xsens") + "/result.json";
  WriteFileAtomic(file, ToJson(r));
  const CalibrationResult back = LoadCalibration(file);
  ASSERT_TRUE(back.gyro && back.accel && back.gyro->applied_residual_rms_rad);
  const AppliedCheck c = CheckApplied(raw, back, g);
  const std::size_t m = c.motion_deg.size(), half = m / 2;
  std::printf("xsens applied: %zu intervals, %zu motions, gyro rms %.4f deg (first half %.4f, second half %.4f); "
              "accel rms %.6f m/s^2; the result says %.4f deg from the file, %s g-sensitivity\n",
              c.intervals, m, c.Rms(0, m), c.Rms(0, half), c.Rms(half, m), c.accel_rms,
              *back.gyro->applied_residual_rms_rad / units::kDeg, back.gyro->g_sensitivity ? "with" : "without");
  for (const std::string& n : back.gyro->model_notes) std::printf("  model: %s\n", n.c_str());
  EXPECT_EQ(c.intervals, 38u);
  EXPECT_LE(c.Rms(0, m), 0.485);
  EXPECT_LE(c.accel_rms, 0.00103);
  // The figure the result reports for its file is the one the independent check finds (other rests, same scale).
  EXPECT_NEAR(*back.gyro->applied_residual_rms_rad / units::kDeg, c.Rms(0, m), 0.1);

  // Independent positions: chi2 of the accelerometer rests' SEMs rejects them (the rests' bias instability,
  // docs/rotation_integration.md), so the fit carries an error per rest (rest_error_floor.hpp); its file keeps
  // the accuracy of the default's (before the floor this setting gave 0.001014 m/s^2).
  CalibrateOptions oi = o;
  oi.position_noise = PositionNoise::kIndependent;
  const CalibrationResult ri = Calibrate(raw, oi);
  ASSERT_EQ(ri.status, CalibrationStatus::kConverged) << ri.message;
  ASSERT_TRUE(ri.accel->error_floor);
  const AppliedCheck ci = CheckApplied(raw, CalibrationFromJson(ToJson(ri), "independent.json"), g);
  std::printf("xsens applied, independent positions: accel error floor %.6f +- %.6f m/s^2 (chi2 %.1f -> %.1f for %d "
              "dof); gyro rms %.4f deg, accel rms %.6f m/s^2\n",
              ri.accel->error_floor->value, ri.accel->error_floor->sd, ri.accel->error_floor->chi2_without,
              ri.accel->error_floor->chi2, ri.accel->error_floor->dof, ci.Rms(0, m), ci.accel_rms);
  EXPECT_EQ(ri.accel->model, "m9");
  EXPECT_LE(ci.accel_rms, 0.00103);
  EXPECT_LE(ci.Rms(0, m), 0.485);

  // Out of sample: calibrated on the first half of the recording only (imu_tk's first 19 rests and the motions
  // between them; the terms chosen there), applied to all of it, checked on the second half's rests and motions.
  const auto iv = ImuTkIntervals(raw);
  ASSERT_EQ(iv.size(), 38u);
  const std::size_t cut = (iv[18].second + iv[19].first) / 2;
  Recording first;
  for (std::size_t i = 0; i < cut; ++i) {
    first.t.push_back(raw.t[i]);
    first.gyro.push_back(raw.gyro[i]);
    first.accel.push_back(raw.accel[i]);
  }
  const CalibrationResult h = Calibrate(first, o);
  ASSERT_EQ(h.status, CalibrationStatus::kConverged) << h.message;
  const AppliedCheck ch = CheckApplied(raw, CalibrationFromJson(ToJson(h), "first-half.json"), g);
  const double gyro_out = ch.Rms(19, m), accel_out = AppliedCheck::Rms(ch.accel_err, 19, ch.accel_err.size());
  std::printf("xsens, calibrated on the first half (%s g-sensitivity): second half's %zu motions %.4f deg, %zu rests "
              "accel rms %.6f m/s^2 (first half's: %.4f deg, %.6f m/s^2)\n",
              h.gyro->g_sensitivity ? "with" : "without", m - 19, gyro_out, ch.accel_err.size() - 19, accel_out,
              ch.Rms(0, 18), AppliedCheck::Rms(ch.accel_err, 0, 19));
  EXPECT_LE(gyro_out, 0.40);
  EXPECT_LE(accel_out, 0.0020);  // measured 0.00169: 19 rests fit m9 less well than 38 (in sample 0.00094)
}

}  // namespace
}  // namespace strapcal
