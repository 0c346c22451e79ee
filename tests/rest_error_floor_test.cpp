// Tests of the error per rest beyond its SEM (rest_error_floor.hpp,
// docs/theory.md §15.10) against truth: accelerometer rests simulated with a
// per-rest error of known size, fitted by NormLM, the floor and the sigma of
// every term compared with the truth over several seeds.
#include "strapcal/rest_error_floor.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
using Eigen::Vector3d;
using Eigen::VectorXd;

namespace {

constexpr double kG = 9.80665;

TriadModel Truth() {
  TriadModel m;
  m.scale_factor = Vector3d(4180.0, -4095.5, 4102.3);  // counts per m/s^2
  m.bias = Vector3d(310.0, -125.0, 42.0);              // counts
  m.misalignment.setZero();
  m.misalignment(0, 1) = 1.2e-3;  // strictly upper triangular: what a norm fit sees (rad)
  m.misalignment(0, 2) = -0.7e-3;
  m.misalignment(1, 2) = 0.4e-3;
  return m;
}

// P rests at random attitudes; each rest's mean has white noise of a
// per-axis sd sigma0 times a factor in [0.3, 3] (rests of different lengths:
// that sd is its SEM), plus, when tau > 0, an error of tau per axis that
// its SEM does not know (input units, m/s^2).
std::vector<PositionMean> Rests(Rng& rng, int P, double sigma0, double tau) {
  const TriadModel t = Truth();
  std::vector<PositionMean> out;
  for (int p = 0; p < P; ++p) {
    const Vector3d f = test::RandomRotation(rng) * Vector3d(0, 0, kG);
    const double factor = 0.3 + 2.7 * rng.Uniform();
    const Vector3d white = test::GaussianVector(rng), extra = test::GaussianVector(rng);
    PositionMean m;
    m.label = "r" + std::to_string(p);
    m.accel = t.Output(f, f) + t.scale_factor.cwiseProduct(sigma0 * factor * white + tau * extra);
    m.accel_sem = t.scale_factor.cwiseAbs() * sigma0 * factor;
    m.gyro_sem = Vector3d::Constant(1.0);
    m.n_samples = 1000;
    out.push_back(m);
  }
  return out;
}

TriadModel Prior() {
  TriadModel p = Truth();
  p.scale_factor = p.scale_factor.cwiseProduct(Vector3d(1 + 2e-3, 1 - 1e-3, 1 + 1e-3));
  p.bias += Vector3d(20, -15, 10);
  p.misalignment.setZero();
  return p;
}

NormOptions M9(ErrorFloorMode mode = ErrorFloorMode::kAuto) {
  NormOptions o;
  o.model = NormModel::kM9;
  o.error_floor.mode = mode;
  return o;
}

// (theta_hat - theta)^T C^-1 (theta_hat - theta) over the nine terms
// [K, B, E_xy, E_xz, E_yz] in their units: chi2 with 9 dof when the
// covariance is honest.
double Mahalanobis(const TriadCalibration& c) {
  const TriadModel t = Truth();
  VectorXd d(9);
  d << c.scale_factor - t.scale_factor, c.bias - t.bias, (*c.misalignment)(0, 1) - t.misalignment(0, 1),
      (*c.misalignment)(0, 2) - t.misalignment(0, 2), (*c.misalignment)(1, 2) - t.misalignment(1, 2);
  return d.dot(c.covariance.ldlt().solve(d));
}

TEST(RestErrorFloor, SolvesTheClosedFormOfEqualSigmas) {
  // Equal sigma s: sum r^2 / (s^2 + f^2) = dof gives f^2 = sum r^2 / dof - s^2.
  VectorXd r(6), s = VectorXd::Constant(6, 0.5);
  r << 1.0, -2.0, 1.5, -0.5, 2.5, -1.0;
  const int dof = 4;
  EXPECT_NEAR(SolveErrorFloor(r, s, dof), std::sqrt(r.squaredNorm() / dof - 0.25), 1e-9);
  EXPECT_EQ(SolveErrorFloor(r * 0.01, s, dof), 0.0);  // chi2 below dof: no floor
  EXPECT_TRUE(std::isinf(ErrorFloorSd(r, s, 0.0, dof)));
  EXPECT_THROW(SolveErrorFloor(r, s, 0), Error);
}

TEST(RestErrorFloor, OptionsValidateAndModesRoundTrip) {
  EXPECT_EQ(ErrorFloorOptions{}.Validate(), "");
  ErrorFloorOptions o;
  o.reject_p = 2;
  EXPECT_NE(o.Validate().find("reject_p = 2"), std::string::npos) << o.Validate();
  o = {};
  o.given = -1;
  EXPECT_NE(o.Validate().find("given = -1"), std::string::npos) << o.Validate();
  NormOptions no;
  no.error_floor.max_iterations = 0;
  EXPECT_NE(no.Validate().find("max_iterations = 0"), std::string::npos) << no.Validate();
  for (ErrorFloorMode m : {ErrorFloorMode::kAuto, ErrorFloorMode::kOff, ErrorFloorMode::kGiven})
    EXPECT_EQ(ParseErrorFloorMode(ToString(m)), m);
  EXPECT_THROW(ParseErrorFloorMode("robust"), UsageError);
}

// A per-rest error ten times the typical SEM: chi2 rejects the SEM weights,
// the floor is fitted within its sigma of the truth, and with it the sigma of
// all nine terms are honest (sum of chi2_9 over the seeds within its spread).
TEST(RestErrorFloor, RecoversAPerRestErrorOfKnownSizeAndGivesHonestSigmaOverSeeds) {
  const int seeds = 20, P = 38;
  const double sigma0 = 20 * units::kMicroG, tau = 200 * units::kMicroG;
  const double zb = test::SigmaBound(seeds + 1);
  double d2 = 0, d2_sem = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    Rng rng(1000 + seed);
    const std::vector<PositionMean> rests = Rests(rng, P, sigma0, tau);
    const TriadCalibration c = NormLM(Sensor::kAccel, rests, kG, Prior(), M9());
    ASSERT_TRUE(c.converged()) << c.message;
    ASSERT_TRUE(c.error_floor) << "seed " << seed << " chi2 " << c.chi2;
    const ErrorFloor& f = *c.error_floor;
    EXPECT_TRUE(c.model_rejected) << "the model check stays that of the SEM weights";
    EXPECT_NEAR(f.chi2, f.dof, 1e-3 * f.dof) << "chi2/dof = 1 with the floor";
    EXPECT_NEAR(f.value, tau, zb * f.sd) << "seed " << seed;
    d2 += Mahalanobis(c);
    d2_sem += Mahalanobis(NormLM(Sensor::kAccel, rests, kG, Prior(), M9(ErrorFloorMode::kOff)));
    if (seed == 1) {  // the result carries it through JSON
      CalibrationResult r;
      r.accel = c;
      r.status = CalibrationStatus::kConverged;
      r.message.clear();
      const CalibrationResult back = CalibrationFromJson(ToJson(r), "floor.json");
      ASSERT_TRUE(back.accel->error_floor);
      EXPECT_DOUBLE_EQ(back.accel->error_floor->value, f.value);
      EXPECT_DOUBLE_EQ(back.accel->error_floor->sd, f.sd);
      EXPECT_EQ(back.accel->error_floor->dof, f.dof);
      EXPECT_NE(r.FullReport().find("error per rest beyond its SEM"), std::string::npos);
    }
  }
  // Each seed's d2 is chi2 with 9 dof when the sigma are honest: the mean over 9 x seeds is 1 within sqrt(2/(9 seeds)).
  const double mean = d2 / (9.0 * seeds), spread = std::sqrt(2.0 / (9.0 * seeds));
  std::printf("rest error floor: mean chi2/term %.3f with the floor, %.3f with the SEM weights alone (1 +- %.3f)\n", mean,
              d2_sem / (9.0 * seeds), spread);
  EXPECT_NEAR(mean, 1.0, zb * spread);
  // The test has the power to see dishonest sigma: those of the SEM weights alone are too small here.
  EXPECT_GT(d2_sem / (9.0 * seeds), 1.0 + zb * spread);
}

// White noise only: the SEM weights are right, chi2 does not reject them, no
// floor is fitted and the result is the SEM weights' to the last bit. A false
// floor has probability reject_p per session; with 20 sessions, two or more
// have probability below 2e-4.
TEST(RestErrorFloor, WhiteNoiseSessionsGetNoFloorAndTheSameResult) {
  const int seeds = 20;
  int floors = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    Rng rng(2000 + seed);
    const std::vector<PositionMean> rests = Rests(rng, 38, 20 * units::kMicroG, 0.0);
    const TriadCalibration a = NormLM(Sensor::kAccel, rests, kG, Prior(), M9());
    const TriadCalibration b = NormLM(Sensor::kAccel, rests, kG, Prior(), M9(ErrorFloorMode::kOff));
    ASSERT_TRUE(a.converged() && b.converged()) << a.message << b.message;
    if (a.error_floor) {
      ++floors;
      continue;
    }
    EXPECT_EQ(a.scale_factor, b.scale_factor) << "seed " << seed;
    EXPECT_EQ(a.bias, b.bias);
    EXPECT_EQ(a.covariance, b.covariance);
    EXPECT_EQ(a.chi2, b.chi2);
  }
  EXPECT_LE(floors, 1);
}

// A given floor is used as it is (the model comparison of --model auto fits
// the simpler model at the richer model's floor).
TEST(RestErrorFloor, AGivenFloorIsUsedAsGiven) {
  Rng rng(77);
  const std::vector<PositionMean> rests = Rests(rng, 38, 20 * units::kMicroG, 0.0);
  NormOptions o = M9(ErrorFloorMode::kGiven);
  o.error_floor.given = 1e-3;
  const TriadCalibration c = NormLM(Sensor::kAccel, rests, kG, Prior(), o);
  ASSERT_TRUE(c.converged() && c.error_floor) << c.message;
  EXPECT_TRUE(c.error_floor->given);
  EXPECT_EQ(c.error_floor->value, 1e-3);
  for (const PositionResidual& r : c.residuals) EXPECT_GE(r.sigma, 1e-3);
  EXPECT_LT(c.error_floor->chi2, c.chi2) << "a floor far above the noise lowers chi2";
}

}  // namespace
