// Tests of a calibration applied to a recording (ApplyCalibration,
// calibration_result.hpp; `strapcal apply`, docs/apply.md): the result file
// read back holds every term it was written with, and the applied output
// matches the simulated truth.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fmt/format.h>
#include <map>

#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

struct Sim {
  Recording rec;
  SimulationTruth truth;
  Session session;
};

Sim SimulateFerraris(const std::string& imu, std::uint64_t seed) {
  Sim s;
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = 100;
  s.session = Simulate(MakeImuPreset(imu, seed), ProcedurePreset("ferraris", 45), Site::At(45, 100), o,
                       [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                         s.rec.t.push_back(t);
                         s.rec.gyro.push_back(g);
                         s.rec.accel.push_back(a);
                       },
                       &s.truth);
  return s;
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
