#pragma once
/// @file levenberg_marquardt.hpp
/// strapcal's one Levenberg–Marquardt driver, used by the norm estimators
/// (norm_calibration.hpp: NormLM, TiltAidedGyro) and by the gyro calibration
/// by rotation integration (rotation_integration.hpp). See docs/levenberg_marquardt.md.
///
/// Minimizes cost(x) = ‖r(x)‖² (r already weighted by the caller). Each trial
/// solves (H + λ D) δ = -g with H = JᵀJ, g = Jᵀr and Marquardt's scaling D =
/// diag(H) (floored at 1e-12 max diag(H), so an unseen direction still gets a
/// finite step); a step is accepted when the new cost is finite and not
/// larger, and then λ ← max(λ/10, min_damping), else λ ← 10 λ.
///
/// Why not Ceres (Debian has 2.1): our problems have 6 to 12 parameters and
/// analytic Jacobians, need no robust loss and no sparse algebra; what they
/// need is exact control of the termination tests and their messages (the
/// paper's λ, μ trace per accepted step), and no second large dependency
/// (Ceres brings glog, gflags and SuiteSparse) for a 100-line loop.
#include <Eigen/Core>
#include <functional>
#include <string>

namespace strapcal {

/// Options of SolveLevenbergMarquardt().
struct LevenbergMarquardtOptions {
  int max_iterations = 100;       ///< trial steps, accepted or not (1)
  /// Stop when the size of an accepted step (LeastSquaresProblem::step_size,
  /// by default max|δ_i|) is below this (1).
  double step_tolerance = 1e-10;
  /// Stop when an accepted step lowers the cost by <= cost_tolerance · cost (1).
  double cost_tolerance = 1e-12;
  double initial_damping = 1e-3;  ///< λ at the start (1)
  double min_damping = 1e-15;     ///< λ never falls below this (1)
  /// A rejected step that raises λ above this ends the run: no step lowers
  /// the cost, so x is a minimum to working precision (1).
  double max_damping = 1e12;
  /// Names the step size in the termination text, e.g. "max relative step".
  std::string step_name = "max normalized step";
  /// Empty when valid, else e.g. "invalid option: max_iterations = 0 (1); expected >= 1".
  std::string Validate() const;
};

/// A least-squares problem for the driver.
struct LeastSquaresProblem {
  /// Residuals r(x) (weighted, m values); the Jacobian dr/dx (m x n) too when J != nullptr.
  std::function<void(const Eigen::VectorXd& x, Eigen::VectorXd* r, Eigen::MatrixXd* J)> evaluate;
  /// Size of the accepted step δ that led to x (1); default max|δ_i|.
  std::function<double(const Eigen::VectorXd& x, const Eigen::VectorXd& step)> step_size;
  /// Optional: after an accepted step, a non-empty text (e.g. "rms residual
  /// 1e-17 m/s^2 at round-off") ends the run as converged.
  std::function<std::string(const Eigen::VectorXd& x)> at_roundoff;
  /// Optional: called after every accepted step (a trace of the iterations).
  std::function<void(const Eigen::VectorXd& x_old, const Eigen::VectorXd& x_new)> accepted;
  /// Evaluate the Jacobian with every trial's residuals and keep it when the
  /// step is accepted, instead of evaluating again at the accepted point: one
  /// evaluation per accepted step instead of two, the same iterates. Pays
  /// when r and J share most of their work and most steps are accepted.
  bool jacobian_with_trial = false;
};

/// How a run ended.
enum class LmTermination {
  kStepTolerance,  ///< step size < step_tolerance
  kCostTolerance,  ///< relative cost decrease <= cost_tolerance
  kRoundoff,       ///< LeastSquaresProblem::at_roundoff said so
  kNoDecrease,     ///< λ > max_damping: no step lowers the cost
  kIterationLimit, ///< max_iterations trial steps: not converged
};

/// What the run gave.
struct LevenbergMarquardtSummary {
  Eigen::VectorXd x;               ///< final point
  Eigen::VectorXd r;               ///< residuals at x
  Eigen::MatrixXd J;               ///< Jacobian at x
  double cost = 0;                 ///< ‖r‖²
  int iterations = 0;              ///< trial steps taken
  LmTermination termination = LmTermination::kIterationLimit;
  /// e.g. "CONVERGENCE (max relative step 3.2e-11 <= 1e-10)" or
  /// "NO_CONVERGENCE (300 iterations, max relative step 1.8 > 1e-10)".
  std::string text;
  bool converged() const { return termination != LmTermination::kIterationLimit; }
};

/// Runs Levenberg–Marquardt from x0. Throws UsageError for invalid options.
LevenbergMarquardtSummary SolveLevenbergMarquardt(const LeastSquaresProblem& problem, const Eigen::VectorXd& x0,
                                                  const LevenbergMarquardtOptions& options);

}  // namespace strapcal
