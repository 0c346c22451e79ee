#pragma once
// Test helpers of rate_table_test.cpp and known_attitude_test.cpp: the
// paper's IMU as truth (and the tests' Gaussian generator, from test_util.hpp).
#include <Eigen/Core>
#include <cmath>
#include <numbers>

#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

namespace strapcal::trad_test {

using test::Normal;  // the tests' one Gaussian generator (test_util.hpp)

inline Site PaperSite() { return Site::At(43.88, 220.0); }

/// The paper's IMU: gyro K = [-652.04, -651.92, 640.89] counts per (deg/h),
/// accel K = [-1869.29, -1922.35, -1984.81] counts per m/s^2, biases as
/// published, misalignments of tens of arcsec (ours), nav-grade noise.
inline ImuModel PaperImu() {
  using units::kArcsec;
  ImuModel m;
  m.name = "paper";
  m.gyro.scale_factor = Eigen::Vector3d(-652.03979492, -651.92169189, 640.88696289) / units::kDegPerHour;
  m.gyro.bias = Eigen::Vector3d(87.96006012, 8.97042561, 43.89432907);
  m.gyro.misalignment << 0, -30, 20, 40, 0, -15, 10, 25, 0;
  m.gyro.misalignment *= kArcsec;
  m.gyro.white_noise_density = Eigen::Vector3d::Constant(0.002 * units::kDegPerSqrtHour);  // rad/sqrt(s)
  m.accel.scale_factor = Eigen::Vector3d(-1869.28808, -1922.35266, -1984.80529);
  m.accel.bias = Eigen::Vector3d(-81.61205292, 9.62585163, -42.87931824);
  m.accel.misalignment << 0, 25, -40, 15, 0, 30, -20, 35, 0;
  m.accel.misalignment *= kArcsec;
  m.accel.white_noise_density = Eigen::Vector3d::Constant(10.0 * units::kMicroG);  // (m/s^2)/sqrt(Hz)
  return m;
}

}  // namespace strapcal::trad_test
