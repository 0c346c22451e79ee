// The one parameter validator (parameter_check.hpp): each rule refuses the
// value that breaks it with the field and the expectation, and accepts the
// presets and ordinary calibrations.
#include "strapcal/parameter_check.hpp"

#include <gtest/gtest.h>

#include <limits>

#include "strapcal/imu_presets.hpp"

namespace strapcal {
namespace {

TriadCalibration Converged(Sensor s) {
  TriadCalibration c;
  c.sensor = s;
  c.status = CalibrationStatus::kConverged;
  c.scale_factor = Eigen::Vector3d(-1870, -1920, 1985);
  c.bias = Eigen::Vector3d(-80, 10, -40);
  c.scale_factor_sd = Eigen::Vector3d::Constant(0.01);
  c.bias_sd = Eigen::Vector3d::Constant(0.1);
  return c;
}

TEST(ParameterCheck, AcceptsEveryImuPresetAndAnOrdinaryCalibration) {
  for (const char* name : {"paper-fog", "nav-fog", "tactical-fog", "mems"}) {
    const ImuPreset p = MakeImuPreset(name, 1);
    for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
      EXPECT_FALSE(CheckTriadModel(p.truth.triad(s), s)) << name << " " << ToString(s);
      EXPECT_FALSE(CheckTriadModel(p.nominal.triad(s), s)) << name << " " << ToString(s);
    }
  }
  EXPECT_FALSE(CheckTriadCalibration(Converged(Sensor::kAccel), true));
}

TEST(ParameterCheck, RefusesAZeroANonFiniteAndASaturatingScaleFactor) {
  for (double k : {0.0, std::numeric_limits<double>::quiet_NaN(), 1e300, 1e-300}) {
    TriadCalibration c = Converged(Sensor::kAccel);
    c.scale_factor(1) = k;
    const auto p = CheckTriadCalibration(c, true);
    ASSERT_TRUE(p) << k;
    EXPECT_EQ(p->field, "scale_factor[1]");
  }
  TriadCalibration c = Converged(Sensor::kAccel);
  c.scale_factor(0) = 0;
  EXPECT_EQ(CheckTriadCalibration(c, true)->what, "0 (counts per m/s^2); a scale factor must be non-zero");
  EXPECT_FALSE(CheckTriadCalibration(c, false)) << "an unconverged triad's estimates are not checked";
}

TEST(ParameterCheck, RefusesAMisalignmentWhoseIPlusEIsSingular) {
  TriadCalibration c = Converged(Sensor::kGyro);
  c.misalignment = -Eigen::Matrix3d::Identity();
  EXPECT_EQ(CheckTriadCalibration(c, true)->field, "misalignment");
  Eigen::Matrix3d e;
  e << 0, 1, 1, 1, 0, 1, 1, 1, 0;
  c.misalignment = e;
  EXPECT_EQ(CheckTriadCalibration(c, true)->field, "misalignment");
  c.misalignment = Eigen::Matrix3d::Constant(1e-3) - 1e-3 * Eigen::Matrix3d::Identity();
  EXPECT_FALSE(CheckTriadCalibration(c, true));
}

TEST(ParameterCheck, RefusesAMisalignmentAngleAboveOneRadianAndAcceptsOneJustBelow) {
  // I + E stays well conditioned here (one off-diagonal term), so only the
  // magnitude rule can refuse it.
  TriadCalibration c = Converged(Sensor::kGyro);
  Eigen::Matrix3d e = Eigen::Matrix3d::Zero();
  e(0, 1) = 2;
  c.misalignment = e;
  const auto p = CheckTriadCalibration(c, true);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->field, "misalignment[0][1]");
  e(0, 1) = 0.99;
  c.misalignment = e;
  EXPECT_FALSE(CheckTriadCalibration(c, true));
}

TEST(ParameterCheck, RefusesAnIPlusEWithAConditionNumberAboveAMillionAndAcceptsOneOfTenThousand) {
  TriadCalibration c = Converged(Sensor::kGyro);
  Eigen::Matrix3d e = Eigen::Matrix3d::Zero();
  e(2, 2) = -(1 - 1e-8);  // I + E = diag(1, 1, 1e-8): not exactly singular
  c.misalignment = e;
  const auto p = CheckTriadCalibration(c, true);
  ASSERT_TRUE(p);
  EXPECT_EQ(p->field, "misalignment");
  e(2, 2) = -(1 - 1e-4);  // condition number 1e4
  c.misalignment = e;
  EXPECT_FALSE(CheckTriadCalibration(c, true));
}

TEST(ParameterCheck, RefusesASecondOrderTermThatCannotBeInvertedOverTheRange) {
  TriadCalibration c = Converged(Sensor::kAccel);
  c.second_order = Eigen::Vector3d(0, 1.0 / (2 * SensorRange(Sensor::kAccel)), 0);
  EXPECT_EQ(CheckTriadCalibration(c, true)->field, "second_order[1]");
  c.second_order = Eigen::Vector3d(0, 1e-5, 0);
  EXPECT_FALSE(CheckTriadCalibration(c, true));
}

TEST(ParameterCheck, RefusesNegativeSigmasAlwaysAndNanSigmasOfAConvergedTriad) {
  TriadCalibration c = Converged(Sensor::kAccel);
  c.bias_sd(2) = -1;
  EXPECT_EQ(CheckTriadCalibration(c, false)->field, "bias_sd[2]");
  c.bias_sd(2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(CheckTriadCalibration(c, false));
  EXPECT_EQ(CheckTriadCalibration(c, true)->field, "bias_sd[2]");
}

TEST(ParameterCheck, RefusesNegativeNoiseAndSaturatingBiasInAModel) {
  TriadModel m;
  m.scale_factor = Eigen::Vector3d(1e6, 1e6, 1e6);
  m.white_noise_density(0) = -1;
  EXPECT_EQ(CheckTriadModel(m, Sensor::kGyro)->field, "white_noise_density[0]");
  m.white_noise_density(0) = 0;
  m.bias(2) = 1e300;
  EXPECT_EQ(CheckTriadModel(m, Sensor::kGyro)->field, "bias[2]");
  m.bias(2) = 0;
  m.g_sensitivity(0, 0) = 1e300;
  EXPECT_EQ(CheckTriadModel(m, Sensor::kGyro)->field, "g_sensitivity[0][0]");
}

TEST(ParameterCheck, RefusesASiteOffTheEarth) {
  Site s = Site::At(43.88, 220);
  EXPECT_FALSE(CheckSite(s));
  s.latitude_deg = 1000;
  EXPECT_EQ(CheckSite(s)->field, "latitude_deg");
  s = Site::At(43.88, 220);
  s.gravity_mps2 = -9.8;
  EXPECT_EQ(CheckSite(s)->field, "gravity_mps2");
}

}  // namespace
}  // namespace strapcal
