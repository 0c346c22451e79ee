#pragma once
/// @file rate_table.hpp
/// Gyro rate test (IEEE Std 952 / GJB 2426A-2004 style, docs/theory.md §8.3):
/// scale factor, cross-coupling (misalignment × scale factor) and bias from
/// constant-rate turns ±ω_r about the vertical with each body axis up in turn,
/// averaged over whole turns so that the horizontal Earth rate cancels.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/session.hpp"

namespace strapcal {

struct Recording;

/// Options of RateTestCalibrate().
struct RateTestOptions {
  /// Batches of the batch-means standard error of each run mean (1). The
  /// once-per-turn Earth-rate modulation is fitted and removed first.
  std::size_t batches = 10;
  /// A body axis must lie within this angle of the rotation axis (deg).
  double up_axis_tolerance_deg = 2.0;
  /// Warn when a rotation axis is further than this from the local vertical (deg).
  double vertical_tolerance_deg = 2.0;
  /// Added in quadrature to each run mean's standard error (counts): the
  /// flicker floor kFlickerFactor * 0.664 B of the noise specification, which
  /// the batch means of one run cannot see (position_mean.hpp). 0: none.
  Eigen::Vector3d sem_floor_counts = Eigen::Vector3d::Zero();
  /// 1σ of each angle of the IMU's placement on the table per axis-up
  /// mounting (the +w and −w runs share it), known to the estimator (arcsec):
  /// a tilt δ of the up axis puts ω·δ on each other axis, so each
  /// cross-coupling K_ji gets K_jj σ and each misalignment E_ji gets σ in
  /// quadrature (docs/rate_table.md). 0: noise only.
  double placement_sd_arcsec = 0.0;
  /// Fewest samples in the whole-turn span of a run (1).
  std::size_t min_samples = 20;
  /// Empty when valid, else e.g. "invalid option: batches = 1 (1); expected >= 2".
  std::string Validate() const;
};

/// What one run contributed.
struct RateRunSummary {
  std::string label;
  int up_axis = 0;                  ///< body axis along the rotation axis (0 x, 1 y, 2 z)
  double up_sign = 1;               ///< +1 when that axis points along `axis`, -1 against it
  double whole_turns = 0;           ///< turns averaged (integer) (1)
  double span_start_s = 0, span_end_s = 0;  ///< whole-turn averaging span (s)
  std::size_t n_samples = 0;
  Eigen::Vector3d mean_input = Eigen::Vector3d::Zero();   ///< whole-turn mean body rate ū (rad/s)
  Eigen::Vector3d mean_output = Eigen::Vector3d::Zero();  ///< N̄ (counts)
  Eigen::Vector3d sem = Eigen::Vector3d::Zero();          ///< 1σ of N̄, batch means (counts)
  Eigen::Vector3d residual = Eigen::Vector3d::Zero();     ///< N̄ − (B + K ū) (counts)
};

/// Result of RateTestCalibrate().
struct RateTestResult {
  /// sensor gyro, model "rate": scale_factor (counts per rad/s), bias
  /// (counts), misalignment E (rad, truth convention of sensor_model.hpp),
  /// all with 1σ; residuals one per run; chi2 over the 3 × runs means.
  TriadCalibration calibration;
  /// K(j, i) = ∂N_j/∂ω_i (counts per rad/s): diagonal = scale factors,
  /// off-diagonal = misalignment × scale factor (A_g2, A_g3 … of the paper).
  Eigen::Matrix3d coupling = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d coupling_sd = Eigen::Matrix3d::Zero();  ///< 1σ of K (counts per rad/s)
  std::vector<RateRunSummary> runs;
  /// One line: runs, turns, rms residual, chi2.
  std::string BriefReport() const;
};

/// Rate test: for each run, takes within the constant-rate window
/// [start_s, end_s] the centred span of the largest whole number of turns
/// n = floor(|rate_radps| (end_s − start_s) / 2π) (nominal rate from the
/// session), and averages the gyro outputs over it (N̄, counts). The
/// whole-turn mean body rate is ū = C0ᵀ a (rate + aᵀ ω_ie^n), with a the
/// rotation axis in ENU and C0 = c_b_n_start: the horizontal Earth rate
/// averages to 0. Runs are grouped by the body axis i along a; in each group
/// N̄_j = c_j + K_ji ū_i is fitted (weighted by the SEM), which for one ±ω_r
/// pair is K_ji = (N̄_j⁺ − N̄_j⁻)/(2ω_r) and c_j = (N̄_j⁺ + N̄_j⁻)/2 − K_ji Ω sin φ
/// (paper §2.6); B_j is the mean of c_j over the three groups.
/// E_ji = K_ji / K_jj (rad). 1σ from the batch-means SEM of the run means.
/// Precondition: every body axis is along the rotation axis in at least two
/// runs of different rate; rotations at constant rate in [start_s, end_s].
/// Throws Error (naming the run) for a run with no whole turn or too few
/// samples, a run with no body axis along its rotation axis, a missing axis
/// group, or runs of one group that do not differ in rate.
/// @param rec recording (t in s, gyro in counts).
/// @param runs constant-rate runs (rate_radps in rad/s, times in s).
/// @param site latitude (deg) and Earth rate (rad/s).
RateTestResult RateTestCalibrate(const Recording& rec, const std::vector<SessionRotation>& runs,
                                 const Site& site, const RateTestOptions& options = {});

/// The rate-test runs of a session: its rotations whose axis (frame "nav",
/// or "body" turned into ENU by c_b_n_start) is within
/// `vertical_tolerance_deg` (deg) of the local vertical, in session order.
/// Throws Error when there are none.
std::vector<SessionRotation> RateRunsFromSession(const Session& session,
                                                 double vertical_tolerance_deg = 2.0);

}  // namespace strapcal
