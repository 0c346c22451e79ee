#pragma once
/// @file known_attitude.hpp
/// Known-attitude (turntable) least squares of one triad from static
/// positions with commanded orientations: classic six-position, 12, cube24,
/// the paper's 24-position test or any other set (docs/theory.md §8.1, §8.2, §6.3).
/// The sets themselves are procedure presets (procedure.hpp, StaticAttitudes).
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// Which parameters are fitted, per axis i.
enum class KnownAttitudeModel {
  kBiasScale,     ///< y_i = B_i + K_i u_i                       (model "m6")
  kMisalignment,  ///< y_i = B_i + Σ_j M_ij u_j                  (model "m12")
  kSecondOrder,   ///< y_i = B_i + Σ_j M_ij u_j + K_i K2_i u_i²   (model "m15")
};
/// "bias-scale", "misalignment", "second-order".
const char* ToString(KnownAttitudeModel m);
/// Inverse of ToString; throws UsageError listing the valid words.
KnownAttitudeModel ParseKnownAttitudeModel(const std::string& word);

/// Options of KnownAttitudeCalibrate().
struct KnownAttitudeOptions {
  Sensor sensor = Sensor::kAccel;
  KnownAttitudeModel model = KnownAttitudeModel::kMisalignment;
  /// 1σ of each of the three angles of a random table pointing (attitude)
  /// error per position (arcsec); only used to report its effect
  /// (pointing_bias_sd …): 1 arcsec ≈ 4.85 µg of accelerometer input.
  double table_pointing_error_arcsec = 0.0;
  /// 1σ of each of the three angles of the table's pointing (placement)
  /// error per position, known to the estimator (arcsec): each position's
  /// variance gets |∂y/∂θ|²σ² (1 arcsec ≈ 4.85 µg at 1 g), so the weights and
  /// every reported 1σ include it (docs/known_attitude.md). 0: noise only.
  double pointing_sd_arcsec = 0.0;
  /// A design direction counts as unseen when its singular value of the
  /// column-normalized, weighted design is below this times the largest (1).
  double rank_tolerance = 1e-8;
  /// Covariance of the means of each axis across positions (counts², P x P,
  /// positions in order; mean_covariance.hpp): given, each axis is solved by
  /// generalized least squares with it and the result has bound_sd. Empty:
  /// independent positions weighted by their standard errors.
  std::array<Eigen::MatrixXd, 3> mean_covariance;
  /// Empty when valid, else "invalid option: field = value (unit); expected …".
  std::string Validate() const;
};

/// Result of KnownAttitudeCalibrate().
struct KnownAttitudeResult {
  /// scale_factor K_i = M_ii (counts per unit), bias (counts), misalignment
  /// E_ij = M_ij/M_ii (rad), second_order K2 (1/unit) when fitted, each with
  /// its 1σ; covariance of the raw per-axis parameters in parameter_names
  /// order ("bias_x", "M_xx", "M_xy", "M_xz", "c2_x", …; c2_i = K_i K2_i);
  /// chi2 over 3P residuals; residuals one per position (norm_after =
  /// |û| − R, extra = |û − u| in the input unit, sigma its 1σ).
  TriadCalibration calibration;
  /// Fitted coefficients M (counts per unit), row i = sensor i.
  Eigen::Matrix3d coefficients = Eigen::Matrix3d::Zero();
  /// Per position: ȳ_p − model (counts), same order as the input.
  std::vector<Eigen::Vector3d> position_residuals;
  /// Reference magnitude R: g (m/s^2) or Ω (rad/s).
  double reference = 0.0;
  /// Predicted 1σ of the bias and scale factor caused by
  /// table_pointing_error_arcsec (counts, counts per unit); not in *_sd.
  Eigen::Vector3d pointing_bias_sd = Eigen::Vector3d::Zero();
  Eigen::Vector3d pointing_scale_factor_sd = Eigen::Vector3d::Zero();
  /// Input error per arcsec of attitude error on a horizontal axis: g·1″
  /// (m/s^2) or Ω·1″ (rad/s).
  double input_error_per_arcsec = 0.0;
  /// Axes on which the second-order term was dropped (unseen by the design).
  std::vector<int> second_order_dropped;
  /// One line: positions, model, rms residual, chi2.
  std::string BriefReport() const;
};

/// Known-attitude least squares. For every position p the commanded
/// attitude C_b^n gives the body input u_p = C_n^b r with r = [0, 0, g]
/// (accel, specific force, m/s^2) or r = ω_ie^n (gyro, rad/s). Per axis i,
/// y_pi = B_i + Σ_j M_ij u_pj (+ c_i u_pi²) is fitted by weighted least
/// squares with weights 1/sem_pi² (the per-position SEM in counts; uniform
/// when a SEM is 0). K_i = M_ii, E_ij = M_ij/M_ii, K2_i = c_i/M_ii.
/// Covariance (AᵀWA)⁻¹ · max(1, χ²/dof) (SEM-based, inflated by the
/// residual scatter when that is larger). A quadratic column that the design
/// cannot separate from the others (e.g. every |u_i| equal) is dropped with a
/// warning. For a gyro the scale factor is seen only through Earth rate
/// (Ω = 15 deg/h): its σ is honest and large.
/// Throws Error for: fewer positions than parameters per axis, a singular
/// design (naming the unseen parameters), a non-finite mean or SEM, a
/// position with no commanded attitude; UsageError for invalid options.
/// @param positions static position means (counts) with c_b_n set.
/// @param site gravity (m/s^2), latitude (deg), Earth rate (rad/s).
KnownAttitudeResult KnownAttitudeCalibrate(const std::vector<PositionMean>& positions, const Site& site,
                                           const KnownAttitudeOptions& options = {});

}  // namespace strapcal
