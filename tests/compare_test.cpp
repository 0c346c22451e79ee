#include "strapcal/compare.hpp"

#include <gtest/gtest.h>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

using namespace strapcal;

namespace {
TriadCalibration Triad(Sensor s, const Eigen::Vector3d& k, const Eigen::Vector3d& b, double k_sd, double b_sd) {
  TriadCalibration t;
  t.sensor = s;
  t.scale_factor = k;
  t.bias = b;
  t.scale_factor_sd.setConstant(k_sd);
  t.bias_sd.setConstant(b_sd);
  return t;
}
CalibrationResult Result(const std::string& method, const Eigen::Vector3d& kg, const Eigen::Vector3d& bg) {
  CalibrationResult r;
  r.method = method;
  r.site = Site::At(43.88, 220);
  r.gyro = Triad(Sensor::kGyro, kg, bg, std::abs(kg(0)) * 1e-4, 0.5);
  return r;
}
const Eigen::Vector3d kK = Eigen::Vector3d(-652.03979492, -651.92169189, 640.88696289) / units::kDegPerHour;
const Eigen::Vector3d kB(87.96006012, 8.97042561, 43.89432907);
}  // namespace

TEST(Compare, ShowsTheScaleFactorInCountsPerDegreePerHourAndTheBiasInDegreesPerHour) {
  const Comparison c = Compare({Result("rate", kK, kB)}, {}, std::nullopt);
  ASSERT_EQ(c.channels.size(), 3u);
  EXPECT_NEAR(c.channels[0].entries[0].scale_factor_paper, -652.03979492, 1e-9);
  // The paper's x gyro bias B/K = -0.13490 deg/h (docs/theory.md §2.3).
  EXPECT_NEAR(c.channels[0].entries[0].bias_eng, -0.13490, 5e-5);
  EXPECT_NEAR(c.channels[0].entries[0].scale_factor_sd_ppm, 100.0, 1e-9);
}

TEST(Compare, ReportsDifferencesWithTheCombinedSigmaAndErrorsAgainstTruth) {
  Eigen::Vector3d k2 = kK;
  k2(0) *= 1.0 + 1094.3e-6;  // the paper's Table 4 - Table 1 on gyro x
  ImuModel truth;
  truth.gyro.scale_factor = kK;
  truth.gyro.bias = kB;
  const Comparison c = Compare({Result("rate", kK, kB), Result("norm-iterative", k2, kB)}, {}, truth);
  const auto& d = c.channels[0].differences.at(0);
  EXPECT_NEAR(d.scale_factor_ppm, 1094.3, 1e-6);
  EXPECT_NEAR(d.scale_factor_sd_ppm, 100.0 * std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(d.scale_factor_sigma, 1094.3 / (100.0 * std::sqrt(2.0)), 1e-6);
  EXPECT_NEAR(c.channels[0].entries[1].scale_factor_error_sigma, 1094.3 / (100.0 * (1.0 + 1094.3e-6)), 1e-6);
  EXPECT_NEAR(c.channels[0].entries[0].scale_factor_error_ppm, 0.0, 1e-9);
  EXPECT_NE(c.Table().find("norm-iterative - rate"), std::string::npos);
  EXPECT_NE(c.ToCsv().find("gyro,x,norm-iterative,"), std::string::npos);
}

TEST(Compare, RefusesResultsOfDifferentImus) {
  Eigen::Vector3d k2 = kK;
  k2(1) *= -1.0;
  try {
    Compare({Result("rate", kK, kB), Result("norm-lm", k2, kB)}, {}, std::nullopt);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("the results are not of the same IMU"), std::string::npos) << e.what();
  }
}

TEST(Compare, RefusesResultsFromDifferentSites) {
  CalibrationResult b = Result("norm-lm", kK, kB);
  b.site = Site::At(30.0, 0);
  EXPECT_THROW(Compare({Result("rate", kK, kB), b}, {}, std::nullopt), Error);
}
