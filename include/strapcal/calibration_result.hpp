#pragma once
/// @file calibration_result.hpp
/// The result of any calibration method, for one triad and for an IMU, with
/// its status; its JSON form ("strapcal-calibration", version 1; field names
/// and units are those of truth.json, so the two compare directly); the
/// calibrated input it gives for a raw output (what `strapcal apply` writes);
/// and the record of a calibration that failed ("strapcal-calibration-failure").
#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/rest_error_floor.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// How a calibration ended. Only kConverged gives an estimate to use.
enum class CalibrationStatus {
  kNotRun,             ///< nothing was solved yet (default)
  kConverged,          ///< converged: the estimate and its sigma are usable
  kNoConvergence,      ///< the iteration limit was reached: the estimate is the last iterate
  kRefusedWeakDesign,  ///< the design cannot see every parameter: nothing solved (--accept-weak-design solves anyway)
  kFailedCheck,        ///< solved, but a check refused the estimate (a scale-factor sign against the commanded attitudes)
  kFailed,             ///< the method could not produce an estimate (e.g. no real lambda, a singular fitted matrix)
};
/// "not-run", "converged", "no-convergence", "refused-weak-design", "failed-check", "failed".
const char* ToString(CalibrationStatus s);
/// Inverse of ToString; throws UsageError naming the words.
CalibrationStatus ParseCalibrationStatus(const std::string& s);

/// One iteration of an estimator, for the convergence plots.
struct IterationTrace {
  Eigen::Vector3d lambda = Eigen::Vector3d::Ones();  ///< scale-factor coefficient (1), -> 1
  Eigen::Vector3d mu = Eigen::Vector3d::Zero();      ///< bias step (counts), -> 0
  double rms_norm_error = 0;                          ///< rms of |u_hat| - R over positions (unit)
};

/// Per-position residual after calibration.
struct PositionResidual {
  std::string label;
  double norm_before = 0;   ///< |u| - R with the prior (unit)
  double norm_after = 0;    ///< |u| - R with the estimate (unit)
  double sigma = 0;         ///< 1-sigma of that residual from the measured noise (unit)
  double extra = 0;         ///< method-specific second residual (tilt-aided: horizontal), (unit)
};

/// A whole turn of a recording after calibration (rotation integration with
/// whole turns): the calibrated rate integrated over the motion.
struct TurnCheck {
  std::string label;            ///< the motion, e.g. "s03-s04"
  int whole_turns = 0;          ///< N: the turn was taken as N x 360 deg
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< main rotation axis, body frame (1)
  double angle_rad = 0;         ///< calibrated angle about `axis` (rad)
  double angle_sd_rad = 0;      ///< 1-sigma: the calibration's covariance and the gyro noise over the turn (rad)
};

/// Calibration of one triad.
struct TriadCalibration {
  Sensor sensor = Sensor::kAccel;
  std::string model = "m6";            ///< "m6", "m9", "m12q", "full" ...
  Eigen::Vector3d scale_factor = Eigen::Vector3d::Ones();   ///< counts per unit, signed
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();           ///< counts
  Eigen::Vector3d scale_factor_sd = Eigen::Vector3d::Zero();///< 1-sigma (counts per unit)
  Eigen::Vector3d bias_sd = Eigen::Vector3d::Zero();        ///< 1-sigma (counts)
  std::optional<Eigen::Matrix3d> misalignment;     ///< E (rad), same convention as truth
  std::optional<Eigen::Matrix3d> misalignment_sd;  ///< 1-sigma (rad)
  std::optional<Eigen::Vector3d> second_order;     ///< K2 (1/unit)
  std::optional<Eigen::Vector3d> second_order_sd;
  std::vector<TurnCheck> turns;         ///< rotation integration with whole turns: each turn, calibrated
  /// Gyros: g-sensitivity G ((rad/s)/(m/s^2)), chosen by the data (the rests'
  /// bias against their specific force). With it, `bias` is the bias at zero
  /// specific force and the calibrated rate is CalibratedInput(y) - G f, f the
  /// calibrated specific force of the same sample (ApplyCalibration).
  std::optional<Eigen::Matrix3d> g_sensitivity;
  std::optional<Eigen::Matrix3d> g_sensitivity_sd;  ///< 1-sigma ((rad/s)/(m/s^2))
  /// Rotation integration: the rms gravity-direction residual over the
  /// transitions (rad) that the file gives when applied (its one constant
  /// bias and its g-sensitivity, ApplyCalibration), next to the fitted one in
  /// `residuals` (whose bias may follow the rests, which no file can carry).
  std::optional<double> applied_residual_rms_rad;
  /// Rotation integration: the time by which the gyro channel lags the
  /// accelerometer channel (s) and its 1-sigma, estimated at the fitted gyro
  /// map (docs/rotation_integration.md#time-offset). Reported, not applied.
  std::optional<double> time_offset_s, time_offset_sd_s;
  /// Optional model terms the data chose or left out, and why (one sentence each).
  std::vector<std::string> model_notes;
  CalibrationStatus status = CalibrationStatus::kNotRun;
  std::string message;                  ///< why status is not kConverged; "" when it is
  int iterations = 0;
  std::string termination;              ///< the solver's criterion, e.g. "CONVERGENCE (max|lambda-1| 3e-13 <= 1e-10)"
  std::vector<IterationTrace> trace;
  std::vector<PositionResidual> residuals;
  // Model check: chi2 = sum (r/sigma)^2 with dof = P - n (or 3P - n ...).
  double chi2 = 0;
  int dof = 0;
  double chi2_p_value = 1;              ///< P(X > chi2) under the model
  bool model_rejected = false;          ///< chi2 above the 99 % quantile
  std::vector<std::string> parameter_names;
  Eigen::MatrixXd covariance;           ///< of parameters in parameter_names order (their units)
  Eigen::VectorXd dilution;             ///< sqrt(diag(F~^-1)), normalized (docs/theory.md §6.2)
  double condition_number = 0;          ///< of the normalized Fisher matrix
  /// 1-sigma Cramér–Rao bound of each parameter (parameter_names order, their
  /// units) under the noise model of the means, positions correlated in time
  /// (docs/theory.md §15.3), with the terms the model leaves out (a prior's
  /// second_order_sd, misalignment_sd) as random effects of their spread
  /// (§15.9 (66)); empty when the estimator had no noise model.
  Eigen::VectorXd bound_sd;
  std::vector<std::string> warnings;
  /// Where the noise model of the position means came from (docs/theory.md
  /// §15.7): "rests" (fitted to the recording's own rests), "prior", "rests and
  /// prior" (each term from one of them), with " (unresolved terms)" when a term
  /// had neither; "independent" for independent positions; "" when unknown.
  std::string noise_source;
  std::string noise_model;  ///< that model's figures and per-term source, in words
  /// Norm fits of accelerometers: the error per rest beyond its SEM that the
  /// weights carry (rest_error_floor.hpp), when the data chose one (chi2 of the
  /// SEM weights rejected the model) or it was given. chi2 above stays that of
  /// the SEM weights, at the final estimate; the sigma are those with the floor.
  std::optional<ErrorFloor> error_floor;

  bool converged() const { return status == CalibrationStatus::kConverged; }
};

/// The reported 1-sigma of each parameter over its bound_sd (1; 1 = at the
/// bound); empty when bound_sd is.
Eigen::VectorXd SigmaToBound(const TriadCalibration& c);

/// The calibrated input of a triad calibration for a raw output y (counts):
/// for models with a second-order term (m12q) the per-axis quadratic
/// x + K2∘x∘x = (y - B)/K is inverted first; then u = (I + E)^-1 x (unit:
/// rad/s or m/s^2).
Eigen::Vector3d CalibratedInput(const TriadCalibration& c, const Eigen::Vector3d& y);

/// One raw sample of an IMU, calibrated (what `strapcal apply` writes): the
/// specific force f = CalibratedInput(accel, y_accel) (m/s^2), or y_accel as
/// given when `accel` is null; the rate w = CalibratedInput(gyro, y_gyro) -
/// G f (rad/s) with the gyro's g-sensitivity G when it has one, or y_gyro as
/// given when `gyro` is null. A gyro with G and no accelerometer calibration
/// takes y_accel as m/s^2.
void ApplyCalibration(const TriadCalibration* gyro, const TriadCalibration* accel, const Eigen::Vector3d& y_gyro,
                      const Eigen::Vector3d& y_accel, Eigen::Vector3d* rate, Eigen::Vector3d* specific_force);

/// Which procedure a recording was calibrated as, and why (calibrate.hpp,
/// docs/procedure_recognition.md).
struct ProcedureReport {
  std::string name;             ///< "ferraris", "multi-pose", "six-rest"
  bool recognized = false;      ///< true: recognised from the data (--procedure auto); false: named by the user
  std::string reason;           ///< what detection found that decided it
  std::string accel_method;     ///< what calibrated the accelerometers ("" = not calibrated)
  std::string gyro_method;      ///< what calibrated the gyros ("" = not calibrated)
  /// Model terms left out, each with why and what to record to get it.
  std::vector<std::string> left_out;
};

/// The terms of a filter (systematic calibration, systematic.hpp) and the
/// 1-sigma of each against time, for the report's charts and tables.
struct StateTrace {
  std::vector<std::string> terms;  ///< "gyro_bias_x", "accel_misalignment_yx", ...
  /// Unit of each term's value and sd: "rad/s" | "m/s^2" (bias), "1" (scale
  /// factor relative to the prior's), "rad" (misalignment), "1/(m/s^2)" (second order), "m" (lever arm).
  std::vector<std::string> units;
  Eigen::VectorXd value, sd, prior_sd;  ///< final estimate, its 1-sigma, the prior 1-sigma (terms' units)
  std::vector<double> t_s;              ///< times of the trace (s)
  Eigen::MatrixXd sd_vs_time;           ///< 1-sigma: one row per t_s, one column per term (terms' units)
};
/// The engineering unit of a StateTrace unit as (factor, name), value in it =
/// value * factor: rad/s -> deg/h, m/s^2 -> ug, 1 -> ppm, rad -> arcsec,
/// 1/(m/s^2) -> ug/g^2, m -> mm; any other unit stays as it is (1, unit).
std::pair<double, std::string> StateTermEngineeringUnit(const std::string& unit);
/// The trace as CSV for plotting elsewhere: a header "t (s),gyro_bias_x sd
/// (deg/h),..." naming each term's engineering unit, then one line per t_s
/// with each term's 1-sigma in that unit.
std::string StateTraceToCsv(const StateTrace& st);

/// Result of a calibration run, both triads optional.
struct CalibrationResult {
  std::string method;                   ///< "norm-iterative", "norm-lm", "tilt-aided", "rate", ...
  Site site;
  std::string source;                   ///< session directory or recording
  std::optional<TriadCalibration> gyro;
  std::optional<TriadCalibration> accel;
  std::vector<std::string> warnings;
  /// kConverged when every triad converged; else the first triad's that did
  /// not (or kFailed when no triad was calibrated), with `message` saying why.
  CalibrationStatus status = CalibrationStatus::kNotRun;
  std::string message = "Calibrate() was not called.";
  std::vector<std::string> positions;   ///< labels of the static windows used, in order
  std::optional<ProcedureReport> procedure;  ///< recordings calibrated by procedure (CalibrateOptions::procedure)
  std::optional<StateTrace> state_trace;     ///< method systematic: its terms and their 1-sigma against time

  /// One line per triad, like Ceres' BriefReport.
  std::string BriefReport() const;
  /// Tables with units (SI, counts and engineering units), termination and model check.
  std::string FullReport() const;
};

/// JSON I/O of results (format "strapcal-calibration", version 1).
std::string ToJson(const CalibrationResult& r);
CalibrationResult CalibrationFromJson(const std::string& text, const std::string& file_for_messages);
CalibrationResult LoadCalibration(const std::string& file);

/// A calibration that produced no result, as `strapcal calibrate --report-failure`
/// records it (JSON format "strapcal-calibration-failure", version 1).
struct CalibrationFailure {
  std::string message;                 ///< the error the user saw, e.g. "norm-iterative: no convergence: ..."
  CalibrationStatus status = CalibrationStatus::kFailed;  ///< kFailed also for input that could not be used
  std::string method, sensor, source;  ///< what was asked for; source = session or recording
  std::vector<std::string> positions;  ///< labels of the session's static positions (may be empty)
  std::optional<Site> site;
};

std::string ToJson(const CalibrationFailure& f);
/// Parses a failure record; throws Error naming the file and the field on bad content.
CalibrationFailure CalibrationFailureFromJson(const std::string& text, const std::string& file_for_messages);
/// True when `text` is a JSON object with "format": "strapcal-calibration-failure".
bool IsCalibrationFailureJson(const std::string& text);

}  // namespace strapcal
