#pragma once
/// @file rest_error_floor.hpp
/// An error per rest beyond the standard error of its mean (docs/theory.md §15.10,
/// docs/rest_error_floor.md).
///
/// A norm fit weights each rest by the standard error of its mean. When chi2
/// rejects that model (on real recordings: attitude-dependent terms the model
/// lacks, bias that wanders between rests, rests whose edges carry motion), the
/// weights are wrong: a rest with a tiny SEM is believed far more than its true
/// error allows, and the reported sigma are too small. The honest weighting
/// adds one variance per rest, the same for every rest,
///
///     var_p = sigma_p² + f²,
///
/// with f solved so that chi2/dof = 1 (the Paule–Mandel estimator of random
/// effects), iterated with the fit. f = 0 is the SEM weighting; f much larger
/// than every sigma_p is equal weights. f is fitted only when the data ask for
/// it: the SEM-only chi2 must reject the model at p < ErrorFloorOptions::reject_p.
#include <Eigen/Core>
#include <string>

namespace strapcal {

/// How a fit treats an error per rest beyond its SEM.
enum class ErrorFloorMode {
  kAuto,   ///< fitted when the SEM-only chi2 rejects the model (p < reject_p), else none
  kOff,    ///< never: each rest its SEM (the weighting before this option)
  kGiven,  ///< the floor `given`, not fitted (a model comparison at one variance model)
};
const char* ToString(ErrorFloorMode m);  ///< "auto", "off", "given"
/// Parses "auto", "off", "given"; throws UsageError naming the accepted words.
ErrorFloorMode ParseErrorFloorMode(const std::string& s);

struct ErrorFloorOptions {
  ErrorFloorMode mode = ErrorFloorMode::kAuto;
  /// kGiven: the floor (input units: m/s^2 for accelerometers, rad/s for gyros), >= 0.
  double given = 0;
  /// kAuto: fit a floor only when the SEM-only chi2 has p below this (1).
  /// 1e-3: a white-noise session gets a floor once in a thousand.
  double reject_p = 1e-3;
  /// Refits at most this many times while the floor settles (1).
  int max_iterations = 30;
  /// Empty when valid, else e.g. "invalid option: reject_p = 2 (1); expected in (0, 1)".
  std::string Validate() const;
};

/// The floor of a fit and what chose it.
struct ErrorFloor {
  double value = 0;          ///< f (input units)
  double sd = 0;             ///< its 1-sigma (input units), from the scatter of chi2 (sqrt(2 dof))
  double chi2_without = 0;   ///< chi2 of the SEM-only fit that chose it
  double p_without = 1;      ///< its p-value
  double chi2 = 0;           ///< chi2 with the floor, at the final estimate (= dof when fitted)
  int dof = 0;
  int iterations = 0;        ///< refits until f settled
  bool given = false;        ///< true: ErrorFloorMode::kGiven, not fitted
};

/// Solves Q(f) = sum_p r_p² / (sigma_p² + f²) = dof for f >= 0 (Q falls with
/// f); 0 when Q(0) <= dof. r and sigma in the same unit, sigma > 0, dof >= 1.
double SolveErrorFloor(const Eigen::VectorXd& r, const Eigen::VectorXd& sigma, int dof);

/// 1-sigma of f: Q scatters by sqrt(2 dof), so sd(f²) = sqrt(2 dof)/|dQ/d(f²)|,
/// sd(f) = sd(f²)/(2 f) (the same unit as r; infinite for f = 0).
double ErrorFloorSd(const Eigen::VectorXd& r, const Eigen::VectorXd& sigma, double f, int dof);

}  // namespace strapcal
