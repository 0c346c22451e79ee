#include "strapcal/levenberg_marquardt.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "strapcal/error.hpp"

namespace strapcal {

std::string LevenbergMarquardtOptions::Validate() const {
  if (max_iterations < 1) return fmt::format("invalid option: max_iterations = {} (1); expected >= 1", max_iterations);
  if (!(step_tolerance > 0) || !std::isfinite(step_tolerance))
    return fmt::format("invalid option: step_tolerance = {} (1); expected > 0", step_tolerance);
  if (!(cost_tolerance >= 0) || !std::isfinite(cost_tolerance))
    return fmt::format("invalid option: cost_tolerance = {} (1); expected >= 0", cost_tolerance);
  if (!(initial_damping > 0) || !(min_damping > 0) || !(max_damping > initial_damping))
    return fmt::format("invalid option: damping {} (min {}, max {}) (1); expected 0 < min, 0 < initial < max",
                       initial_damping, min_damping, max_damping);
  return {};
}

LevenbergMarquardtSummary SolveLevenbergMarquardt(const LeastSquaresProblem& pb, const Eigen::VectorXd& x0,
                                                  const LevenbergMarquardtOptions& o) {
  using Eigen::MatrixXd;
  using Eigen::VectorXd;
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  LevenbergMarquardtSummary s;
  s.x = x0;
  pb.evaluate(s.x, &s.r, &s.J);
  s.cost = s.r.squaredNorm();
  double damping = o.initial_damping;
  double last_step = std::numeric_limits<double>::infinity();
  VectorXd rn;
  MatrixXd Jn;
  while (s.iterations < o.max_iterations) {
    ++s.iterations;
    const MatrixXd H = s.J.transpose() * s.J;
    const VectorXd g = s.J.transpose() * s.r;
    VectorXd D = H.diagonal();
    const double dmax = std::max(D.maxCoeff(), 1e-300);
    for (int i = 0; i < D.size(); ++i) D(i) = std::max(D(i), 1e-12 * dmax);
    const MatrixXd A = H + damping * MatrixXd(D.asDiagonal());
    const VectorXd step = -A.ldlt().solve(g);
    const VectorXd xn = s.x + step;
    pb.evaluate(xn, &rn, pb.jacobian_with_trial ? &Jn : nullptr);
    const double cn = rn.squaredNorm();
    if (!(std::isfinite(cn) && step.allFinite() && cn <= s.cost)) {
      damping *= 10;
      if (damping > o.max_damping) {
        s.termination = LmTermination::kNoDecrease;
        s.text = fmt::format("CONVERGENCE (no step lowers the cost; damping {:.2g} > {:.2g})", damping, o.max_damping);
        return s;
      }
      continue;
    }
    const double dec = s.cost - cn;
    if (pb.accepted) pb.accepted(s.x, xn);
    s.x = xn;
    if (pb.jacobian_with_trial) {
      s.r.swap(rn);
      s.J.swap(Jn);
    } else {
      pb.evaluate(s.x, &s.r, &s.J);
    }
    s.cost = cn;
    damping = std::max(damping / 10, o.min_damping);
    last_step = pb.step_size ? pb.step_size(s.x, step) : step.cwiseAbs().maxCoeff();
    if (last_step < o.step_tolerance) {
      s.termination = LmTermination::kStepTolerance;
      s.text = fmt::format("CONVERGENCE ({} {:.2g} <= {:.2g})", o.step_name, last_step, o.step_tolerance);
      return s;
    }
    if (pb.at_roundoff) {
      const std::string why = pb.at_roundoff(s.x);
      if (!why.empty()) {
        s.termination = LmTermination::kRoundoff;
        s.text = fmt::format("CONVERGENCE ({})", why);
        return s;
      }
    }
    if (dec <= o.cost_tolerance * s.cost) {
      s.termination = LmTermination::kCostTolerance;
      s.text = fmt::format("CONVERGENCE (relative cost decrease {:.2g} <= {:.2g})", s.cost > 0 ? dec / s.cost : 0.0,
                           o.cost_tolerance);
      return s;
    }
  }
  s.termination = LmTermination::kIterationLimit;
  s.text = fmt::format("NO_CONVERGENCE ({} iterations, {} {:.2g} > {:.2g})", s.iterations, o.step_name, last_step,
                       o.step_tolerance);
  return s;
}

}  // namespace strapcal
