#pragma once
/// @file calibrate.hpp
/// The calibration workflow: from a session (the windows of its static
/// positions and rotations, given by the user or the simulator) and its
/// recording, or from a recording alone (its rests found by static
/// detection), through the position means and the estimators to one result
/// with its status. The CLI, the Python module and the page call this and
/// nothing below it. See docs/calibrate.md.
///
/// The walk of one calibration: the options are checked (UsageError) → the
/// recording is checked (CheckRecording) → the site is resolved (the session's,
/// overridden by gravity_mps2, latitude_deg, height_m) → the windows are
/// averaged (AverageSessionWindows, with the prior's flicker floor) or the
/// rests detected (DetectStatic) → each triad goes to the method's estimator,
/// whose checks travel with it (the prior's magnitude against the means, the
/// design, the scale-factor signs against commanded attitudes) → the gyros by
/// rotation integration where asked → the result, whose status says whether
/// it may be used.
///
/// Errors: UsageError for invalid options or a method that cannot use the
/// input given (e.g. known-attitude without orientations); Error for input
/// that cannot be used at all (a recording that is not finite or too short, a
/// window outside it, too few positions, a prior the means do not fit, no
/// static intervals found). Every other outcome is a result: `status` is
/// kConverged, or says why not (no convergence, weak design refused, a check
/// failed) with `message`.
///
/// Messages name the CLI flags (`--accept-weak-design`); each option below
/// names its flag: the option's name with dashes, less a unit suffix
/// (accept_weak_design ↔ --accept-weak-design, gravity_mps2 ↔ --gravity), so a
/// front end maps the advice to its own control mechanically.
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/procedure_recognition.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/rotation_integration.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/session.hpp"
#include "strapcal/sigma_target.hpp"
#include "strapcal/static_detector.hpp"
#include "strapcal/systematic.hpp"

namespace strapcal {

/// The calibration methods (CLI --method).
enum class Method {
  kNormIterative,  ///< "norm-iterative": the paper's iteration, model m6 (gyros and accelerometers)
  kNormLM,         ///< "norm-lm": Levenberg-Marquardt on the norm, models m6, m9, m12q
  kTiltAided,      ///< "tilt-aided": accelerometers by norm-lm, then gyros along and across the vertical
  kRate,           ///< "rate": rate-table test of the gyros (rate_table.hpp)
  kKnownAttitude,  ///< "known-attitude": least squares with the commanded attitudes
  kSixPosition,    ///< "six-position": known-attitude on exactly 6 positions
  kPos24,          ///< "pos24": known-attitude on exactly 24 positions
  kSystematic,     ///< "systematic": a navigation Kalman filter through the rotations between rests (systematic.hpp)
};
const char* ToString(Method m);
/// Parses the words of ToString; throws UsageError listing them.
Method ParseMethod(const std::string& s);
/// Every method, in the order above.
std::vector<Method> AllMethods();
/// True for the methods that need no attitudes: norm-iterative, norm-lm, tilt-aided.
bool IsNormMethod(Method m);

/// Which triads to calibrate (CLI --sensor).
enum class SensorChoice { kAuto, kGyro, kAccel, kBoth };
const char* ToString(SensorChoice s);                ///< "auto", "gyro", "accel", "both"
SensorChoice ParseSensorChoice(const std::string& s);///< throws UsageError

/// How the gyros are calibrated (CLI --gyro-method).
enum class GyroMethod {
  kAuto,                 ///< the method itself on session windows; rotation integration on detected rests (tilt-aided: itself)
  kMethod,               ///< the method itself (norm methods: Earth rate; needs gyros that sense it)
  kRotationIntegration,  ///< rotation integration between the rests (rotation_integration.hpp): MEMS gyros
  kNone,                 ///< not at all (the same as sensor accel)
};
const char* ToString(GyroMethod m);                  ///< "auto", "method", "rotation-integration", "none"
GyroMethod ParseGyroMethod(const std::string& s);    ///< throws UsageError

/// Factory values per triad: the start of the norm methods and the source of
/// their scale-factor signs, and the noise specification whose flicker floor
/// each mean's standard error gets (position_mean.hpp). A triad not given is
/// taken from the session's nominal values.
struct Prior {
  std::optional<TriadModel> gyro;
  std::optional<TriadModel> accel;
  std::string source;  ///< the file, for messages ("" when built in memory)
};
/// Reads a prior: a JSON file with "gyro" and/or "accel" objects like those of
/// truth.json (scale_factor and bias required). Throws Error naming the file and field.
Prior LoadPrior(const std::string& file);
/// The same on the text of a prior; `file` names it in messages (and is its source).
Prior PriorFromJsonText(const std::string& text, const std::string& file);

/// Options of Calibrate(). Each names its CLI flag.
struct CalibrateOptions {
  Method method = Method::kNormLM;            ///< --method
  SensorChoice sensor = SensorChoice::kAuto;  ///< --sensor; auto: gyro for rate, else both
  /// --model. Norm methods: m6, m9, m12q ("" = m6 on session windows).
  /// Known-attitude methods: bias-scale, misalignment, second-order ("" =
  /// misalignment for accelerometers, bias-scale for gyros, on a session).
  /// "auto" (and "" on a recording without a session): the richest model the
  /// positions identify: for norm methods the first of m12q, m9, m6 (gyros:
  /// m9, m6; norm-iterative: m6) whose normalized Fisher information is
  /// neither singular nor weak (AnalyzeDesign, docs/theory.md §5.4); for
  /// known attitude the first of second-order, misalignment, bias-scale that
  /// the positions determine. What was left out, why, and what to record to
  /// get it is in result.procedure.left_out (or a warning without a procedure).
  std::string model;
  GyroMethod gyro_method = GyroMethod::kAuto;                 ///< --gyro-method
  GyroBiasMode gyro_bias = GyroBiasMode::kRestInterpolated;   ///< --gyro-bias (rotation integration)
  double trim_s = 2.0;          ///< --trim: dropped at each end of a session's window (s)
  int max_iterations = 0;       ///< --max-iterations of the norm methods; 0 = theirs (50 iterative, 300 LM)
  bool accept_weak_design = false;     ///< --accept-weak-design: solve a singular or weak design anyway (a warning says so)
  std::optional<double> gravity_mps2;  ///< --gravity: local gravity (m/s^2), instead of the session's or normal gravity
  std::optional<double> latitude_deg;  ///< --latitude: geodetic latitude (deg), instead of the session's
  std::optional<double> height_m;      ///< --height: height above the ellipsoid (m), with --latitude
  /// --accel-calibration: tilt-aided takes the vertical, and rotation
  /// integration the gravity directions, from this accelerometer calibration
  /// instead of calibrating the accelerometers in this run.
  std::optional<TriadCalibration> accel_calibration;
  /// --procedure (recordings without a session): unset = the multi-pose path
  /// of before (m9 on detected rests, rotation integration); auto = recognised
  /// from the rests and motions (procedure_recognition.hpp); or named. The
  /// procedure then decides the methods (ferraris: known-attitude on the
  /// faces found, rotation integration with whole turns; six-rest: `method`
  /// as on a session, m6, gyros by Earth rate; multi-pose: as unset), and
  /// result.procedure says what was recognised, why, and what was used.
  /// Detection then takes its base level from the quietest part of the
  /// recording (no long first rest needed) and chooses the threshold by m6.
  std::optional<RecordedProcedure> procedure;
  /// The recording's gyro column is in rad/s (read with --gyro-unit): whole
  /// turns are then measured (N = nearest multiple of 360 deg) instead of
  /// taken as one turn each.
  bool gyro_in_radps = false;
  /// --turn-heading-sd: 1-sigma of how far a whole turn ends from its start
  /// about the vertical (deg); see RotationIntegrationOptions.
  double turn_heading_sd_deg = 0.1;
  /// --placement-error-deg: 1σ of each angle of the table's placement
  /// (pointing) error per position (deg), known to the table methods
  /// (known-attitude, six-position, pos24, rate), whose reported 1σ then
  /// include it (docs/known_attitude.md, docs/rate_table.md). 0: noise only.
  double placement_error_deg = 0.0;
  /// --init, --window, --multipliers, --min-duration, --edge-trim, --min-intervals:
  /// static detection of a recording without a session (its `reference` is set from the site).
  StaticDetectorOptions detector;
  /// --position-noise: the noise model of the position means of the norm,
  /// tilt-aided and known-attitude methods (mean_covariance.hpp). Correlated:
  /// fitted to the rests, each term the prior's where the rests do not
  /// determine it (docs/theory.md §15.7); prior, rests: from one of them only.
  PositionNoise position_noise = PositionNoise::kCorrelated;
  /// --method systematic: the filter's options (systematic.hpp; flags
  /// --samples, --frame, --second-order, --zupt-interval-s, --rest-trim-s,
  /// --min-rest-s, --max-passes, --zupt-noise-mps). It calibrates both
  /// triads at once on the session's static windows (used whole: the
  /// filter trims them by systematic.trim_s) or on the detected rests, and
  /// needs a prior with the noise figures of both triads (the session's
  /// nominal values or --prior) and the latitude. Its result carries the
  /// state_trace; the triads' chi2 is that of the zero-velocity innovations.
  SystematicOptions systematic;
  /// --max-sigma TERM=VALUE: the largest 1σ accepted per term (sigma_target.hpp).
  /// A miss is status kFailedCheck, its message naming the rests too short for
  /// their noise and the dwell each needs (or what else to record). Terms not
  /// named have their default (the widest factory tolerance), whose miss is a
  /// warning only (none with accept_weak_design).
  std::vector<SigmaTarget> max_sigma;
  /// Empty when valid, else e.g. "invalid option: trim = -1 (s); expected >= 0".
  std::string Validate() const;
};

/// Calibrates from a session and its recording (t in s, outputs in counts or
/// SI as the session says): the session's positions are averaged over their
/// windows less trim_s at each end; its rotations serve the rate method.
/// `prior` triads replace the session's nominal values.
CalibrationResult Calibrate(const Session& session, const Recording& recording, const CalibrateOptions& options,
                            const Prior& prior = {});

/// Calibrates a recording without a session: its rests are found by static
/// detection (options.detector); the norm methods fit the accelerometers (m9
/// by default; with no prior, from an ellipsoid fit with positive scale
/// factors), the gyros by rotation integration between the rests. Needs the
/// local gravity (options.gravity_mps2, or latitude_deg for normal gravity).
CalibrationResult Calibrate(const Recording& recording, const CalibrateOptions& options, const Prior& prior = {});

/// Convenience: a session (its directory or its session.json) with its own
/// recording (session.json's "recording", read with `reader`, by default
/// SessionReaderOptions(session): strapcal's imu.csv).
CalibrationResult CalibrateSession(const std::string& session_path, const CalibrateOptions& options,
                                   const Prior& prior = {}, const std::optional<ReaderOptions>& reader = std::nullopt);

/// How a front end's reader flags change the reader's defaults for an input
/// (the session's imu.csv preset, or the general defaults); empty: none given.
using ReaderOverride = std::function<ReaderOptions(const ReaderOptions& base)>;

/// True when `input` is one session: a single directory, or a single `.json`
/// file. Never throws: a path that cannot be examined (a link loop, no
/// permission) is not a directory here, and the reader names its cause.
bool IsSessionInput(const std::vector<std::string>& input);

/// What `strapcal calibrate INPUT... [--session FILE]` does with its inputs,
/// for every front end: one session directory or session.json (with its own
/// recording: CalibrateSession), recording files with `session_file`, or
/// recording files alone (rests detected). Lines the reader skipped become a
/// warning. Throws Error for an input that does not exist ("cannot open the
/// file ... (expected a session directory or a recording file)"), UsageError
/// for `session_file` with a session directory, and what Calibrate() throws.
CalibrationResult CalibrateInput(const std::vector<std::string>& input, const std::string& session_file,
                                 const CalibrateOptions& options, const Prior& prior = {},
                                 const ReaderOverride& reader = {});

}  // namespace strapcal
