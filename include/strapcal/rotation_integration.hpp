#pragma once
/// @file rotation_integration.hpp
/// Gyro calibration for gyros too noisy to see Earth rate (MEMS), by
/// integrating the calibrated rate between consecutive static intervals and
/// matching the gravity direction the accelerometers measure after the motion
/// (Tedaldi, Pretto, Menegatti, ICRA 2014; docs/theory.md §9.3). See
/// docs/rotation_integration.md.
///
/// Model (strapcal convention, sensor_model.hpp): y - B = diag(K)(I + E) w,
/// so the calibrated rate is w = M (y - B) with M = (I + E)^-1 diag(1/K)
/// (rad/s per count). All 9 entries of M are fitted (3 scale factors and 6
/// misalignments: with the accelerometer frame as reference, the rotational
/// part of E is visible here, unlike in a norm method). B comes from the
/// rest periods (GyroBiasMode): by default, for each motion, interpolated
/// linearly in time between the gyro means of the rests before and after
/// it; or the mean over all rests; or refined in the fit (12 parameters).
///
/// Residual of transition k -> k+1: r_k = R_k^T v_k - v_{k+1} (1), where
/// v = f/‖f‖ is the unit specific force of an interval from the calibrated
/// accelerometer means, and R_k = Π_j Exp(M(ȳ_j - B) dt_j) integrates the
/// body rotation from the last sample of interval k to the first of k+1
/// (ȳ_j the mean of samples j and j+1, dt_j = t_{j+1} - t_j; exact
/// exponential per step, midpoint rate). Levenberg-Marquardt with the
/// analytic Jacobian (right-perturbation of the product, right Jacobian of
/// SO(3) per step). |r_k| is the angle (rad) between the predicted and the
/// measured gravity direction.
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/position_mean.hpp"

namespace strapcal {

/// Where the gyro bias used in the integration comes from.
enum class GyroBiasMode {
  /// Per motion, linear in time between the gyro means of the rest before
  /// and the rest after (follows MEMS bias drift; 9 fitted parameters).
  kRestInterpolated,
  kRestMean,  ///< one bias, the sample-weighted mean over all rests (9 fitted parameters)
  kFit,       ///< one bias, refined in the fit from the rest mean (12 parameters)
};
const char* ToString(GyroBiasMode m);                 ///< "rest-interpolated", "rest-mean", "fit"
GyroBiasMode ParseGyroBiasMode(const std::string& s); ///< throws UsageError

/// Options of RotationIntegrationGyro.
struct RotationIntegrationOptions {
  int max_iterations = 100;       ///< LM trial steps (1)
  /// Stop when the largest step of a normalized parameter (ΔM_ij/max|M_ii|,
  /// ΔB_i·max|M_ii| in rad/s) is below this (1), or when an accepted step lowers
  /// the cost by <= cost_tolerance·cost.
  double tolerance = 1e-10;
  double cost_tolerance = 1e-14;
  GyroBiasMode bias = GyroBiasMode::kRestInterpolated;
  std::size_t min_transitions = 9;///< fewer transitions: Error (1)
  /// Transitions whose gravity direction changes by less than this carry
  /// little information about the scale; they are kept, but when fewer than
  /// 3 transitions exceed it the design is refused (deg).
  double min_rotation_deg = 20.0;
  /// Transitions k (rest k to rest k+1) that are whole turns (N x 360 deg,
  /// back to the attitude they started from; 0 = not a whole turn), one entry
  /// per transition or empty. A turn about the vertical does not move the
  /// gravity direction: its rotation about the vertical is constrained to
  /// the start's instead (docs/rotation_integration.md#whole-turns).
  std::vector<int> whole_turns;
  /// 1-sigma of how far a whole turn ends from its start about the vertical
  /// (deg): 0.1 for a box turned by hand against a stop.
  double turn_heading_sd_deg = 0.1;
  /// Gyro g-sensitivity (counts per m/s^2), when known (e.g. from the rests
  /// of six faces, GyroGSensitivityFromRests): during each motion the bias
  /// then follows G (f(t) - f interpolated between the rests), f the
  /// calibrated specific force at each sample.
  std::optional<Eigen::Matrix3d> g_sensitivity_counts;
  /// Threads integrating the transitions (each on its own; the result does
  /// not depend on it, bit for bit): 1 = serial (the default), 0 = one per
  /// core, at most 8. Small problems (under ~4000 samples of motion per
  /// thread) use fewer. Serial by default because each evaluation waits for
  /// its slowest thread: on a busy machine two threads took 2-3x the wall
  /// time of one (docs/rotation_integration.md). Whatever it says, the start
  /// search's candidate costs and the time offset's two shifted integrations
  /// (coarse jobs, each serial inside) run side by side, one per core.
  unsigned threads = 1;
  std::string Validate() const;   ///< empty when valid
};

/// Calibrates the gyros from the static intervals of `rec` and the
/// accelerometer calibration `accel` of the same IMU.
/// @param prior starting M and B: when null (the usual case), B is the rest
///   mean and M an isotropic scale found by a search over the peak rate of
///   the motions (0.1 to 100 rad/s), then the best of the 8 axis signs.
/// Result: sensor kGyro, model "rotation-integration"; scale_factor K
/// (counts per rad/s), misalignment E (rad, all 6 off-diagonal entries),
/// bias B (counts) with 1-sigma from s²(J^T J)^-1, s² = Σ|r|²/(2T - n)
/// (two independent components per unit-vector residual); the bias sd, when
/// not fitted, from the scatter of the interval means. `residuals` hold one
/// entry per transition: norm_before/norm_after = angle (rad) with the start
/// and the estimate, sigma = s (rad), extra = the rotation angle (rad).
/// Whole turns (options.whole_turns) add one row each, their rotation about
/// the vertical over turn_heading_sd, weighted against the predicted
/// gravity-direction noise; `turns` then reports each with its calibrated
/// angle and 1-sigma.
/// Status: kConverged, kNoConvergence (the last iterate is kept), kFailed for
/// a singular fitted matrix. Throws Error for fewer than min_transitions
/// transitions, too few real rotations, a missing accelerometer calibration,
/// non-finite data.
TriadCalibration RotationIntegrationGyro(const Recording& rec, const std::vector<StaticInterval>& intervals,
                                         const TriadCalibration& accel, const RotationIntegrationOptions& options,
                                         const TriadModel* prior = nullptr);

/// Gyro bias against specific force over the rests: b_k = B0 + G f_k per
/// axis by least squares weighted by the rests' gyro SEM (counts), f_k the
/// rests' specific force through `accel` (m/s^2). Six faces identify G
/// (column j from the +j and -j faces).
struct GSensitivityFit {
  Eigen::Matrix3d g = Eigen::Matrix3d::Zero();     ///< G (counts per m/s^2)
  Eigen::Matrix3d g_sd = Eigen::Matrix3d::Zero();  ///< 1-sigma (counts per m/s^2)
  Eigen::Vector3d b0 = Eigen::Vector3d::Zero();    ///< bias at zero specific force (counts)
  Eigen::Vector3d b0_sd = Eigen::Vector3d::Zero(); ///< 1-sigma of b0 (counts)
  double chi2_without = 0;  ///< chi2 of the rests' gyro means about their weighted mean (G = 0) (1)
  double chi2_with = 0;     ///< chi2 with G fitted (1)
  int dof_without = 0, dof_with = 0;
  /// True when G lowers chi2 significantly (F test at 1 %): the bias differs
  /// between the faces more than its noise explains.
  bool significant = false;
  /// With a GSensitivityEarth: G in the calibrated frame, M G less the Earth
  /// rate's vertical part ((rad/s)/(m/s^2)), and its 1-sigma.
  std::optional<Eigen::Matrix3d> g_si, g_si_sd;
};
/// What the fit of G knows once the gyro map is fitted (docs/theory.md §9.6).
/// A rest's gyro mean holds the Earth rate: Ω sin L along the vertical u =
/// f/|f|, which is (Ω sin L/g) I in G unless removed, and Ω cos L along the
/// body's north, unknown without the heading: a scatter between rests of
/// heading-averaged covariance (Ω cos L)²/2 (I - u uᵀ).
struct GSensitivityEarth {
  Eigen::Matrix3d gyro_map = Eigen::Matrix3d::Identity();  ///< M (rad/s per count): w = M (y - B)
  /// 1-sigma of each entry of δM M⁻¹ (1): the scale factors' relative sigma on
  /// the diagonal, the misalignment sigma off it. With the accelerometers'
  /// (from `accel`), it enters G's sigma: G = M G_c moves by δM M⁻¹ G, and a
  /// specific force off by Δ f moves G by -G Δ.
  Eigen::Matrix3d gyro_map_relative_sd = Eigen::Matrix3d::Zero();
  double earth_rate_radps = 7.2921150e-5;                  ///< Ω (rad/s)
  double gravity_mps2 = 9.80665;                           ///< g (m/s^2)
  /// Latitude (deg). Unknown: the vertical part stays in G's diagonal and
  /// its spread over the globe (sin L uniform: variance (Ω/g)²/3) enters
  /// the diagonal's sigma; the scatter takes cos²L at its mean, 2/3.
  std::optional<double> latitude_deg;
};
/// Throws Error for fewer than 5 rests or a design that does not identify G.
/// Without `earth` the Earth rate is neither removed nor in the weights (the
/// choice of G, before the gyro map is known).
GSensitivityFit GyroGSensitivityFromRests(const std::vector<StaticInterval>& rests, const TriadCalibration& accel,
                                          const GSensitivityEarth* earth = nullptr);

/// Chooses the gyro g-sensitivity of a recording by the data: G from the
/// rests (GyroGSensitivityFromRests) when it is significant on all of them and,
/// fitted on the first half of the rests in time, predicts the gyro means of
/// the second half better than their constant bias does (a hold-out: drift
/// between the rests cannot pass for G). nullopt when the rests cannot
/// identify G (fewer than 10, or not spanning three axes).
struct GSensitivityChoice {
  GSensitivityFit fit;           ///< on all the rests
  bool used = false;             ///< significant and confirmed by the hold-out
  double holdout_ss_without = 0; ///< second half: weighted sum of squares about the first half's mean bias (1)
  double holdout_ss_with = 0;    ///< second half: about the first half's b0 + G f (1)
  std::string reason;            ///< one sentence for the report
};
/// With `earth` (a gyro map from a fit without G, and the latitude), the
/// choice is made on the gyro means less the Earth rate's vertical part, its
/// horizontal part in the weights (docs/theory.md §9.6): on a FOG, the
/// vertical Earth rate alone would otherwise pass for a diagonal G.
std::optional<GSensitivityChoice> ChooseGyroGSensitivity(const std::vector<StaticInterval>& rests,
                                                         const TriadCalibration& accel,
                                                         const GSensitivityEarth* earth = nullptr);

/// Per transition k -> k+1, the angle (rad) between the gravity direction of
/// rest k carried over the motion by the applied gyro rate (ApplyCalibration:
/// the file's constant bias and its g-sensitivity) and that of rest k+1: what
/// a user gets from the calibration file, with nothing interpolated between
/// the rests.
std::vector<double> AppliedGravityResiduals(const Recording& rec, const std::vector<StaticInterval>& rests,
                                            const TriadCalibration& gyro, const TriadCalibration& accel);

/// The body rotation over samples [from, to] of `rec` (from the attitude at
/// t[from] to that at t[to], as a DCM whose columns are the later body axes in
/// the earlier body frame): the product of Exp(M (ȳ_j - b_j) dt_j) with the
/// midpoint rate, b_j interpolated linearly in time from b0 (at t[from]) to b1
/// (at t[to]) (counts). M maps counts to rad/s, e.g. (I + E)^-1 diag(1/K), or
/// the identity for a recording already in rad/s. Throws Error for a span
/// outside the recording.
Eigen::Matrix3d IntegrateRotation(const Recording& rec, std::size_t from, std::size_t to, const Eigen::Matrix3d& M,
                                  const Eigen::Vector3d& b0, const Eigen::Vector3d& b1);

}  // namespace strapcal
