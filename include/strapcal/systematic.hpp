#pragma once
/// @file systematic.hpp
/// Systematic calibration: the IMU is navigated (strapdown, local-level ENU
/// frame at a fixed site) through a sequence of rotations between rests, and
/// an error-state Kalman filter estimates every error term from the velocity
/// errors they cause, with zero velocity known at each rest (PSINS's
/// "systematic calibration", after Xie Bo, JCIT 2011; see docs/systematic.md).
///
/// Sensor model: that of sensor_model.hpp, y - B = diag(K)(I + E)u (+ K2∘u∘u
/// for accelerometers), counts. The common rotation of both triads is not
/// observable (it is the body attitude), so one triad defines the body frame:
/// its misalignment is lower triangular (E_xy = E_xz = E_yz = 0: sensor x is
/// body x, sensor y lies in the body x-y plane), the other triad's is full.
/// SystematicFrameEquivalent() writes a truth in that convention.
///
/// Filter states (error = computed - true): attitude error φ (rad, ENU) and
/// velocity error δv (m/s); per triad the bias β = δB/K (rad/s | m/s^2), the
/// relative scale factor κ = δK/K (1) and the misalignment ε (rad) (gyro 6 +
/// accel 3 terms, or 3 + 6); optionally the accelerometer second-order term
/// δK2 (1/(m/s^2)); the bias drift of each channel as Gauss-Markov states
/// (strapcal's model of bias instability, simulator.hpp) plus random walk;
/// and per channel the mean drift over the rests, so that the reported bias
/// is the mean bias over the rests (what truth.json calls session_bias).
///
/// Procedure: align at the first rest, navigate every sample (rotation
/// vector with the two-sample coning correction, velocity with the rotation
/// and sculling corrections), propagate the covariance every update interval
/// with the transition accumulated over the samples, update with zero
/// velocity every `zupt_interval_s` at the rests. Nothing is fed back within
/// a pass (estimates the data have not yet separated would move the
/// navigation off the truth); the calibration takes the correction after each
/// pass over the whole sequence, and passes repeat (Gauss-Newton on the whole
/// sequence) until the last correction is a small fraction of its 1-sigma.
/// The final filtered estimate of a constant term uses the whole sequence.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <functional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/session.hpp"
#include "strapcal/simulator.hpp"  // SampleOutput, BiasInstabilityComponents
#include "strapcal/static_detector.hpp"

namespace strapcal {

/// Which triad defines the body frame (its misalignment is lower triangular).
enum class SystematicFrame { kAccelerometers, kGyros };
const char* ToString(SystematicFrame f);  ///< "accelerometers", "gyros"
/// Parses "accelerometers" or "gyros"; throws UsageError naming both.
SystematicFrame ParseSystematicFrame(const std::string& word);

/// The same IMU with its body frame turned so that the misalignment of the
/// frame's triad is lower triangular, as a systematic calibration reports it.
/// Outputs for the same physical motion are unchanged; K changes at second
/// order, B not at all. Use it to compare a truth with an estimate.
ImuModel SystematicFrameEquivalent(const ImuModel& m, SystematicFrame frame);

/// A rest: samples [i0, i1) of the recording, during which the IMU stood still.
struct RestWindow {
  std::string label;
  std::size_t i0 = 0, i1 = 0;
};
/// The static positions of a session as rests of `rec`. A sample belongs to a
/// position when it lies in the position's window: its time (rates), or its
/// whole interval (t_{k-1}, t_k] (increments).
std::vector<RestWindow> RestsFromSession(const Session& session, const Recording& rec, SampleOutput samples);
/// Detected static intervals (static_detector.hpp) as rests.
std::vector<RestWindow> RestsFromIntervals(const std::vector<StaticInterval>& intervals);

/// Analytic coarse alignment at rest: C_b^n (body to ENU) from the mean body
/// rate (rad/s) and specific force (m/s^2), gravity up and the horizontal
/// Earth rate North. Throws Error when the force is zero.
Eigen::Matrix3d CoarseAlignment(const Eigen::Vector3d& mean_rate_b, const Eigen::Vector3d& mean_force_b);

/// Strapdown navigation at a fixed site in the local-level ENU frame, from
/// angle and velocity increments (rad, m/s): attitude by the rotation vector
/// with the two-sample coning correction, velocity with the rotation and
/// sculling corrections, the turning of the ENU frame with the Earth, normal
/// gravity and the Coriolis term. The site does not move (no transport rate).
class Strapdown {
 public:
  Strapdown(const Site& site, const Eigen::Matrix3d& c_b_n, const Eigen::Vector3d& v_n = Eigen::Vector3d::Zero());
  /// One sample: increments over (t - dt, t] (rad, m/s), dt (s).
  void Update(const Eigen::Vector3d& dtheta, const Eigen::Vector3d& dv, double dt);
  /// Removes estimated errors (error = computed - true): C <- exp([φ×]) C, v <- v - δv.
  void Correct(const Eigen::Vector3d& phi, const Eigen::Vector3d& dv);
  Eigen::Matrix3d c_b_n() const { return q_.toRotationMatrix(); }
  const Eigen::Quaterniond& quaternion() const { return q_; }
  const Eigen::Vector3d& velocity() const { return v_; }  ///< (m/s), ENU
  /// Attitude at the middle of the last interval and its velocity increment in ENU (m/s).
  const Eigen::Matrix3d& last_c_mid() const { return c_mid_; }
  const Eigen::Vector3d& last_dv_n() const { return dv_n_; }

 private:
  Eigen::Quaterniond q_;
  Eigen::Vector3d v_, w_ie_, g_n_;
  Eigen::Vector3d prev_dth_ = Eigen::Vector3d::Zero(), prev_dv_ = Eigen::Vector3d::Zero();
  bool have_prev_ = false;
  Eigen::Matrix3d c_mid_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d dv_n_ = Eigen::Vector3d::Zero();
};

/// Options of SystematicCalibrate().
struct SystematicOptions {
  SampleOutput samples = SampleOutput::kRates;  ///< what the recording holds: rates (counts) or increments (counts·s)
  SystematicFrame frame = SystematicFrame::kAccelerometers;
  bool second_order = false;  ///< estimate the accelerometer second-order terms K2 (3 more states)
  /// Estimate the inner lever arms (size effect, 6 more states): the places of
  /// accelerometers x and y relative to accelerometer z, body frame (m). The
  /// navigation point is accelerometer z's place: a common offset of all three
  /// leaves the velocity at every rest zero and is not observable. They are
  /// seen through the centripetal and tangential accelerations of the turns
  /// (docs/systematic.md#lever-arms), so they need turns about two body axes or more.
  bool lever_arms = false;
  double lever_arm_sd_mm = 100;  ///< prior 1-sigma of each lever-arm component about 0 (mm)
  // Prior 1-sigma of each term about the prior ImuModel (loose: the data decide).
  double gyro_bias_sd_degph = 10;             ///< (deg/h)
  double gyro_scale_factor_sd_ppm = 5000;     ///< (ppm)
  double gyro_misalignment_sd_arcsec = 600;   ///< (arcsec)
  double accel_bias_sd_ug = 10000;            ///< (ug)
  double accel_scale_factor_sd_ppm = 5000;    ///< (ppm)
  double accel_misalignment_sd_arcsec = 600;  ///< (arcsec)
  double accel_second_order_sd_ug_per_g2 = 1000;  ///< (ug/g^2)
  double initial_tilt_sd_deg = 1;      ///< of the coarse alignment's level (deg)
  double initial_heading_sd_deg = 10;  ///< of its heading (deg)
  double zupt_interval_s = 2;  ///< zero-velocity updates at rest, and the longest covariance step (s)
  double trim_s = 0.5;         ///< dropped at each end of a rest before its updates (s)
  double min_rest_s = 2;       ///< rests shorter than this after trimming are not used (s)
  double min_align_s = 5;      ///< the alignment rest (the first used) must last this long (s)
  /// Drift components (Gauss-Markov) with a shorter correlation time are
  /// white noise at the update interval (s).
  double drift_state_min_tau_s = 0.5;
  /// Zero-velocity measurement noise (m/s); 0: from the accelerometer
  /// quantization step of the prior (uniform, q/(K sqrt 12)).
  double zupt_noise_mps = 0;
  int max_passes = 8;          ///< passes over the sequence, >= 1
  double step_tolerance = 0.01;  ///< stop when every term's last correction is below this times its 1-sigma (1)
  /// Observability: a term whose 1-sigma after the first pass is above this
  /// fraction of its prior 1-sigma is not determined by the sequence (Error) (1).
  double max_sigma_ratio = 0.1;
  /// A rest moves when a 1-s mean rate leaves its mean by more than this
  /// (or 10 sigma of the noise), or its rate is not the Earth rate (deg/s).
  double rest_rate_tolerance_deg_s = 0.05;
  /// The same for the specific force (mg).
  double rest_force_tolerance_mg = 2;
  /// Latitude check: the site latitude must agree with the one the rests'
  /// calibrated gyro and accelerometer means give within this many sigma (1).
  double latitude_check_sigma = 5;
  bool check_latitude = true;
  /// Called now and then with the pass (1-based) and the fraction of it done.
  std::function<void(int pass, double fraction)> progress;
  /// Empty when valid, else e.g. "invalid option: zupt_interval_s = 0 (s); expected > 0".
  std::string Validate() const;
};

/// One estimated term.
struct SystematicTerm {
  std::string name;  ///< "gyro_bias_x", "gyro_scale_factor_x", "gyro_misalignment_xy", "accel_second_order_z",
                     ///< "accel_lever_arm_x_y" (accelerometer x's lever arm, its body-y component), ...
  /// Unit of value and sd: bias B/K (rad/s | m/s^2); scale factor K/K_prior - 1
  /// and its sd sigma_K/K ("1"); misalignment E_ij ("rad"); second order K2 ("1/(m/s^2)"); lever arm ("m").
  std::string unit;
  double value = 0;
  double sd = 0;        ///< posterior 1-sigma
  double prior_sd = 0;  ///< prior 1-sigma
};

/// What the last pass saw at one rest.
struct SystematicRest {
  std::string label;
  double start_s = 0, end_s = 0;  ///< window used for the updates (s)
  int updates = 0;                ///< zero-velocity updates (3 components each)
  double chi2 = 0;                ///< sum of normalized squared innovations (1)
  double rms_innovation_mps = 0;  ///< (m/s)
  double rms_innovation_first_pass_mps = 0;  ///< (m/s)
  double rms_predicted_mps = 0;   ///< rms of the predicted innovation 1-sigma (m/s)
  Eigen::Matrix3d c_b_n = Eigen::Matrix3d::Identity();  ///< navigated attitude at the rest's last update
};

/// Result of SystematicCalibrate().
struct SystematicResult {
  ImuModel estimate;                 ///< K, B (mean over the rests), E (frame convention), K2; noise as the prior
  /// Estimated inner lever arms (options.lever_arms): column i is accelerometer
  /// i's place relative to accelerometer z, body frame (m); column z is zero.
  /// Zero when not estimated.
  Eigen::Matrix3d accel_lever_arms_m = Eigen::Matrix3d::Zero();
  ImuModel prior;
  SystematicFrame frame = SystematicFrame::kAccelerometers;
  std::vector<SystematicTerm> terms;
  Eigen::MatrixXd covariance;        ///< of the terms' values, in their units, in `terms` order
  /// State 1-sigma against time for the charts: trace_t_s (s) and trace_sd
  /// (one row per point, one column per term, the terms' units), last pass.
  std::vector<double> trace_t_s;
  Eigen::MatrixXd trace_sd;
  std::vector<SystematicRest> rests;
  double chi2 = 0;                   ///< innovations of the last pass: sum nu^2/S
  int dof = 0;                       ///< scalar updates
  double chi2_p_value = 1;
  bool model_rejected = false;       ///< chi2 above its 99 % quantile
  int passes = 0;
  bool converged = false;
  std::string termination;
  std::vector<double> pass_steps;    ///< largest |correction|/sigma of each pass (1)
  std::vector<double> pass_rms_innovation_mps;
  double latitude_from_rests_deg = 0, latitude_from_rests_sd_deg = 0;  ///< NaN when not checked
  std::size_t samples = 0;           ///< navigated samples
  double duration_s = 0;             ///< navigated time (s)
  double seconds = 0;                ///< wall time of the calibration (s)
  Eigen::Matrix3d initial_c_b_n = Eigen::Matrix3d::Identity();  ///< alignment of the last pass
  std::vector<std::string> warnings;

  /// Index of a term by name, or -1.
  int TermIndex(const std::string& name) const;
  /// One line: rests, samples, passes, chi2, the typical 1-sigma of each group.
  std::string BriefReport() const;
  /// Every term with its 1-sigma and prior in engineering units (deg/h, ug,
  /// ppm, arcsec, ug/g^2), the passes and the innovations per rest.
  std::string FullReport() const;
  /// strapcal's result form: both triads with K (counts per unit), B
  /// (counts), E (rad), K2, their 1-sigma and covariance (bias counts, scale
  /// factor counts per unit, misalignment rad), per-pass trace (lambda =
  /// K_new/K_old, mu = B step in counts, rms innovation m/s), per-rest
  /// residuals (norm_before/after = rms velocity innovation of the first and
  /// last pass (m/s), sigma = predicted, extra = chi2 of the rest), chi2.
  CalibrationResult ToCalibrationResult(const Site& site, const std::string& source) const;
  /// {"t_s": [...], "terms": [...], "units": [...], "sd": [[...], ...]}: the trace for charts.
  std::string TraceToJson() const;
};

/// Systematic calibration of both triads from one recording.
/// @param rec samples in counts (options.samples says rates or increments), t in s.
/// @param rests the rests, in time order, not overlapping; the first one long
///   enough (min_align_s) is the alignment, earlier ones are not used.
/// @param site latitude (deg), height, gravity (m/s^2), Earth rate (rad/s).
/// @param prior starting K, B, E, K2 and the noise specification
///   (white_noise_density, bias_instability, random_walk, quantization_counts).
/// Throws Error (exit 1) with a message naming what is wrong for: a recording
/// that is never at rest, a rest outside the recording or not at rest, no
/// noise specification, a site latitude that disagrees with the rests, a
/// term the sequence does not determine (naming it and the motion it needs);
/// UsageError for invalid options.
SystematicResult SystematicCalibrate(const Recording& rec, const std::vector<RestWindow>& rests, const Site& site,
                                     const ImuModel& prior, const SystematicOptions& options = {});

}  // namespace strapcal
