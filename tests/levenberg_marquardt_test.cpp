// Tests of the one Levenberg-Marquardt driver (levenberg_marquardt.hpp) on
// problems with known minima, and of each of its terminations.
#include "strapcal/levenberg_marquardt.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "strapcal/error.hpp"

namespace strapcal {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;

LeastSquaresProblem Rosenbrock() {
  LeastSquaresProblem p;
  p.evaluate = [](const VectorXd& x, VectorXd* r, MatrixXd* J) {
    r->resize(2);
    (*r)(0) = 10 * (x(1) - x(0) * x(0));
    (*r)(1) = 1 - x(0);
    if (J) {
      J->resize(2, 2);
      *J << -20 * x(0), 10, -1, 0;
    }
  };
  return p;
}

}  // namespace

TEST(LevenbergMarquardt, FindsTheMinimumOfRosenbrocksFunctionFromTheClassicStart) {
  LevenbergMarquardtOptions o;
  const LevenbergMarquardtSummary s = SolveLevenbergMarquardt(Rosenbrock(), VectorXd(Eigen::Vector2d(-1.2, 1)), o);
  ASSERT_TRUE(s.converged()) << s.text;
  EXPECT_NEAR(s.x(0), 1.0, 1e-9);
  EXPECT_NEAR(s.x(1), 1.0, 1e-9);
  EXPECT_LT(s.cost, 1e-20);
  EXPECT_EQ(s.text.rfind("CONVERGENCE (", 0), 0u) << s.text;
}

TEST(LevenbergMarquardt, RecoversTheParametersOfAnExponentialFromExactData) {
  // y = a exp(b t), a = 2.5, b = -0.7, at 20 points; start 50 % off.
  LeastSquaresProblem p;
  p.evaluate = [](const VectorXd& x, VectorXd* r, MatrixXd* J) {
    r->resize(20);
    if (J) J->resize(20, 2);
    for (int i = 0; i < 20; ++i) {
      const double t = 0.25 * i, e = std::exp(x(1) * t);
      (*r)(i) = x(0) * e - 2.5 * std::exp(-0.7 * t);
      if (J) J->row(i) << e, x(0) * t * e;
    }
  };
  LevenbergMarquardtOptions o;
  o.step_name = "max step";
  const LevenbergMarquardtSummary s = SolveLevenbergMarquardt(p, VectorXd(Eigen::Vector2d(1.25, -0.35)), o);
  ASSERT_TRUE(s.converged()) << s.text;
  EXPECT_NEAR(s.x(0), 2.5, 1e-10);
  EXPECT_NEAR(s.x(1), -0.7, 1e-10);
  EXPECT_EQ(s.J.rows(), 20);  // the Jacobian at the end, for the covariance
}

TEST(LevenbergMarquardt, StopsAtTheIterationLimitAsNoConvergence) {
  LevenbergMarquardtOptions o;
  o.max_iterations = 2;
  o.step_name = "max relative step";
  const LevenbergMarquardtSummary s = SolveLevenbergMarquardt(Rosenbrock(), VectorXd(Eigen::Vector2d(-1.2, 1)), o);
  EXPECT_FALSE(s.converged());
  EXPECT_EQ(s.termination, LmTermination::kIterationLimit);
  EXPECT_EQ(s.iterations, 2);
  EXPECT_EQ(s.text.rfind("NO_CONVERGENCE (2 iterations, max relative step ", 0), 0u) << s.text;
}

TEST(LevenbergMarquardt, AWrongJacobianEndsAsNoStepLowersTheCost) {
  // r = x with J = -1: every step goes uphill, so the damping grows past its limit.
  LeastSquaresProblem p;
  p.evaluate = [](const VectorXd& x, VectorXd* r, MatrixXd* J) {
    *r = x;
    if (J) *J = -MatrixXd::Identity(1, 1);
  };
  const LevenbergMarquardtSummary s = SolveLevenbergMarquardt(p, VectorXd::Constant(1, 3.0), {});
  EXPECT_EQ(s.termination, LmTermination::kNoDecrease);
  EXPECT_EQ(s.x(0), 3.0);
  EXPECT_EQ(s.text, "CONVERGENCE (no step lowers the cost; damping 1e+13 > 1e+12)");
}

TEST(LevenbergMarquardt, RoundOffAndTraceCallbacksAreHonoured) {
  LeastSquaresProblem p = Rosenbrock();
  int accepted = 0;
  p.accepted = [&](const VectorXd&, const VectorXd&) { ++accepted; };
  p.at_roundoff = [](const VectorXd& x) -> std::string { return std::abs(x(0) - 1) < 1e-3 ? "close enough" : ""; };
  const LevenbergMarquardtSummary s = SolveLevenbergMarquardt(p, VectorXd(Eigen::Vector2d(-1.2, 1)), {});
  EXPECT_EQ(s.termination, LmTermination::kRoundoff);
  EXPECT_EQ(s.text, "CONVERGENCE (close enough)");
  EXPECT_GT(accepted, 0);
  EXPECT_LE(accepted, s.iterations);
}

TEST(LevenbergMarquardtOptions, DefaultsAreValidAndBadOnesAreNamed) {
  EXPECT_EQ(LevenbergMarquardtOptions{}.Validate(), "");
  LevenbergMarquardtOptions o;
  o.max_iterations = 0;
  EXPECT_EQ(o.Validate(), "invalid option: max_iterations = 0 (1); expected >= 1");
  EXPECT_THROW(SolveLevenbergMarquardt(Rosenbrock(), VectorXd::Zero(2), o), UsageError);
  o = {};
  o.step_tolerance = 0;
  EXPECT_EQ(o.Validate(), "invalid option: step_tolerance = 0 (1); expected > 0");
}

}  // namespace strapcal
