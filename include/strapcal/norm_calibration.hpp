#pragma once
/// @file norm_calibration.hpp
/// Norm ("modulus-square") calibration of one sensor triad from static
/// positions, without knowing the attitudes (docs/theory.md §3–§5).
///
/// At rest the input of a triad has a known magnitude R in every attitude:
/// R = g (m/s^2) for accelerometers, R = Omega (rad/s) for gyros. With the
/// calibration map (SI inside, counts outside)
///
///     u_hat = T diag(s) (y - b),  s = 1/K,
///     T = [[1, -a_yz, a_zy], [0, 1, -a_zx], [0, 0, 1]]   (m9, m12q; T = I for m6)
///
/// (m12q also inverts a per-axis quadratic x + q∘x∘x = diag(s)(y - b) before T),
/// the estimators fit ‖u_hat_p‖ = R over the positions p.
///
/// Reported convention: that of sensor_model.hpp, y - B = diag(K)(I + E) u,
/// so K = 1/s, B = b and E = T^-1 - I (strictly upper triangular). Compare
/// with TriangularEquivalent(truth): the rotational part of a misalignment is
/// invisible to a norm method (docs/theory.md §5.2).
///
/// Sign rule: ‖u_hat‖ does not depend on the sign of s_i, so a norm method
/// cannot see the sign of a scale factor (8 mirrored solutions). The sign of
/// each estimated scale factor is the sign of the prior's; give a prior with
/// the correct signs (factory values, or one coarsely known orientation).
#include <Eigen/Core>
#include <array>
#include <limits>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/statistics.hpp"  // Chi2PValue, RegularizedGammaQ

namespace strapcal {

/// Parameter set fitted by a norm method.
enum class NormModel {
  kM6,    ///< K, B per axis (the paper's model): 6 parameters
  kM9,    ///< + 3 non-orthogonalities (triangular E): 9 parameters
  kM12q,  ///< + per-axis quadratic K2 (1/unit): 12 parameters
};
const char* ToString(NormModel m);  ///< "m6", "m9", "m12q"
/// Parses "m6", "m9", "m12q"; throws UsageError naming the accepted words.
NormModel ParseNormModel(const std::string& s);
/// Number of parameters of a model (6, 9, 12).
int ParameterCount(NormModel m);

/// Options of the norm estimators.
struct NormOptions {
  NormModel model = NormModel::kM6;
  /// Iteration limit; 0 = the method's default (50 for NormIterative, 300 for
  /// NormLM and TiltAidedGyro). Each LM trial step, accepted or not, counts.
  int max_iterations = 0;
  /// NormIterative stops when max|lambda - 1| < tolerance and
  /// max|mu_i/K_i|/R < tolerance (1). NormLM/TiltAidedGyro stop when the
  /// largest step of a normalized parameter (kappa = dK/K, beta = dB/(K R),
  /// misalignment in rad, q R) is < tolerance (1).
  double tolerance = 1e-10;
  /// LM also stops when an accepted step lowers the cost by <= cost_tolerance·cost (1).
  double cost_tolerance = 1e-12;
  /// Refuse a design with any normalized dilution above this (1); docs/theory.md §5.4.
  double max_dilution = 10.0;
  /// Refuse a design whose normalized Fisher condition number exceeds this (1).
  double max_condition = 1e8;
  /// Warn for gyros when sigma_eff/Omega exceeds this (1); docs/theory.md §6.5.
  double max_gyro_noise_ratio = 0.1;
  /// Solve anyway on a singular or weak design, with a warning; otherwise such a
  /// design is refused (status kRefusedWeakDesign, nothing solved). CLI: --accept-weak-design.
  bool accept_weak_design = false;
  /// Geodetic latitude of the site (deg), for the gyro sign check against
  /// commanded attitudes; NaN: gyro signs are not checked (accelerometer
  /// signs need no latitude).
  double latitude_deg = std::numeric_limits<double>::quiet_NaN();
  /// Covariance of the means of the triad's three axes across positions
  /// (counts², P x P each, positions in order; mean_covariance.hpp). Given,
  /// NormLM and TiltAidedGyro solve by generalized least squares with it and
  /// NormIterative keeps the paper's iteration with its σ by the sandwich
  /// formula (docs/theory.md §15.3); every result then has bound_sd. Empty:
  /// independent positions with the standard errors of the means.
  std::array<Eigen::MatrixXd, 3> mean_covariance;
  /// NormLM, accelerometers, independent positions: an error per rest beyond
  /// its SEM, fitted when chi2 rejects the SEM weights (rest_error_floor.hpp,
  /// docs/theory.md §15.10). The result's error_floor says what was used.
  ErrorFloorOptions error_floor;

  /// Empty when valid, else e.g. "invalid option: tolerance = -1 (1); expected > 0".
  std::string Validate() const;
};

/// Identifiability of a design, computed before solving (docs/theory.md §5.4, §6.2).
struct DesignAnalysis {
  std::vector<std::string> parameter_names;  ///< normalized parameters, e.g. "kappa_x", "beta_x", "a_yz", "q_x"
  Eigen::MatrixXd fisher;       ///< normalized Fisher information F~ = sum_p g_p g_p^T (1)
  int n_parameters = 0;
  int rank = 0;
  double condition_number = 0;  ///< lambda_max/lambda_min of F~ (inf when singular)
  /// sqrt(diag(F~^-1)): std = D·sigma/R for kappa and misalignment (1, rad),
  /// D·sigma for the bias (input units); inf for a parameter the design cannot see.
  Eigen::VectorXd dilution;
  bool singular = false;        ///< rank < n_parameters or condition > max_condition
  bool weak = false;            ///< some dilution > max_dilution
  /// Empty when the design is fine; else what cannot be seen and what to add.
  std::string message;
};

/// Normalized Fisher information of the norm-only problem, from the measured
/// input directions d_p = u_hat_p/‖u_hat_p‖ calibrated by `prior`
/// (m6: g_p = [d_x², d_y², d_z², -d_x, -d_y, -d_z]; m9/m12q: the same Jacobian
/// of ‖u_hat‖/R extended to the other parameters).
/// @param reference R: Omega (rad/s) for gyros, g (m/s^2) for accelerometers.
/// Throws Error for bad input (non-finite means, zero prior scale factor).
DesignAnalysis AnalyzeDesign(Sensor sensor, const std::vector<PositionMean>& positions,
                             double reference, const TriadModel& prior,
                             const NormOptions& options);

/// The same for the tilt-aided gyro problem (two residuals per position,
/// heading the only nuisance; docs/theory.md §7.2).
DesignAnalysis AnalyzeTiltAidedDesign(const std::vector<PositionMean>& positions,
                                      const TriadCalibration& accel, const Site& site,
                                      const TriadModel& gyro_prior, const NormOptions& options);

/// The paper's iteration, docs/theory.md §3.3 (m6 only): per iteration
/// u_hat = (y - B)/K, least squares [u_hat², u_hat]·RES = R² (columns scaled by
/// 1/R², 1/R, solved by QR), lambda = RES_1:3^(-1/2), mu = -RES_4:6∘K/(2 RES_1:3),
/// K <- lambda∘K, B <- B + mu. lambda and mu of every iteration are in `trace`.
/// Covariance: algebraic least squares s²(J^T J)^-1, J rows [-2u_i²/K_i, -2u_i/K_i],
/// s² = ‖rho‖²/(P - 6) when P - 6 >= 3, else 4R²·mean(sigma_eff²).
/// @param sensor which triad (chooses the position field: gyro or accel).
/// @param reference R: Omega (rad/s) or g (m/s^2).
/// @param prior starting K (counts per unit, non-zero, signs kept) and B (counts).
/// Result status (calibration_result.hpp): kConverged; kNoConvergence
/// within the iteration limit (the last iterate is kept); kRefusedWeakDesign
/// for a singular or weak design unless options.accept_weak_design; kFailed
/// when some RES_i <= 0 (no real lambda); kFailedCheck when the positions carry
/// commanded attitudes and a calibrated axis reads against them (the prior's
/// sign is wrong; gyros only with options.latitude_deg). Throws Error for bad
/// input: fewer than 6 positions, a bad prior, a non-finite mean, a prior
/// with which the means do not read about R (CheckInputMagnitude).
TriadCalibration NormIterative(Sensor sensor, const std::vector<PositionMean>& positions,
                               double reference, const TriadModel& prior,
                               const NormOptions& options);

/// Levenberg–Marquardt on the weighted radial residual r_p = (‖u_hat_p‖ - R)/sigma_eff,p,
/// docs/theory.md §4, for options.model m6, m9 or m12q.
/// sigma_eff,p = (d_p^T diag(sem/|K|)² d_p)^½ (input units) from the per-axis
/// standard errors of the means (PositionMean::*_sem) and the prior K.
/// Covariance s²(J^T J)^-1 with s² = chi2/(P - n) when P - n >= 3, else the a-priori 1;
/// chi2 = sum r_p² with P - n degrees of freedom, model_rejected above its 99 % quantile.
/// Same statuses and errors as NormIterative (the solver is levenberg_marquardt.hpp:
/// no step lowering the cost at damping 1e12 is a convergence to working precision).
TriadCalibration NormLM(Sensor sensor, const std::vector<PositionMean>& positions,
                        double reference, const TriadModel& prior, const NormOptions& options);

/// Tilt-aided gyro calibration, docs/theory.md §7: v_p = f_hat_p/‖f_hat_p‖ from the
/// calibrated accelerometer means; per position r1 = v_p^T w_hat_p - Omega sin(lat)
/// and r2 = ‖w_hat_p - (v_p^T w_hat_p) v_p‖ - Omega cos(lat), each divided by its
/// sigma (radial projection of the gyro SEM on v_p and on the horizontal
/// direction), fitted by the same LM. In `residuals`, norm_before/norm_after
/// hold r1 and `extra` holds r2 after the fit (rad/s). The sign check covers
/// the gyros and the accelerometer calibration `accel` (its vertical).
/// @param accel a calibration of the accelerometers of the same IMU (e.g. NormLM).
/// @param site latitude (deg) and Earth rate (rad/s).
TriadCalibration TiltAidedGyro(const std::vector<PositionMean>& positions,
                               const TriadCalibration& accel, const Site& site,
                               const TriadModel& gyro_prior, const NormOptions& options);


}  // namespace strapcal
