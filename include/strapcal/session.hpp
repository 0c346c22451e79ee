#pragma once
/// @file session.hpp
/// A calibration session: where a recording's static positions and rotations
/// are (time windows, in seconds or in sample indices), what is known about
/// them (commanded orientations, rotation axes and rates or angles), the site
/// and the IMU's nominal values. Read from and written to `session.json`,
/// documented field by field in docs/session.md. `strapcal simulate` writes
/// one with every field; `strapcal detect --write-session` writes a template
/// of a real recording for the user to check; a user can write one by hand.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

struct Recording;

/// A time window of a recording: [start_s, end_s] in seconds, or samples
/// [start_sample, end_sample) (0-based, end exclusive) of the recording.
struct SessionWindow {
  double start_s = 0, end_s = 0;             ///< (s); for a sample window, set by ResolveWindows()
  std::optional<std::size_t> start_sample;   ///< (samples) when the window was given in samples
  std::optional<std::size_t> end_sample;     ///< (samples), exclusive
};

/// A static dwell of the procedure.
struct SessionPosition : SessionWindow {
  std::string label;            ///< e.g. "ENU", "p07"
  /// Commanded body-to-ENU DCM C_b^n; known-attitude methods need it, norm methods do not.
  std::optional<Eigen::Matrix3d> c_b_n;
  std::string orientation;      ///< ENU letters of c_b_n when level, else "" (then the quaternion serves)
  // What `detect --write-session` saw, for the user checking the template; calibrations ignore it.
  std::optional<Eigen::Vector3d> accel_mean;  ///< mean accelerometer output (the recording's accel unit)
  std::optional<Eigen::Vector3d> specific_force_mps2;  ///< mean specific force in the body frame (m/s^2)
  std::string up_axis;                        ///< body axis nearest to up, e.g. "+z", "-x"; "" when tilted
  std::string suggested_orientation;          ///< ENU letters with that axis up; heading not known
};

/// A rotation of the procedure: at constant rate (a rate table; `start_s`..`end_s`
/// spans the constant-rate part only) or by a total angle (a motion by hand).
struct SessionRotation : SessionWindow {
  std::string label;
  std::string frame = "nav";    ///< "nav": axis in ENU; "body": axis in the body frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< unit rotation axis
  double rate_radps = 0;        ///< signed rate about `axis` (rad/s); 0 when not at constant rate
  double turns = 0;             ///< turns at constant rate (may be fractional); 0 when not given
  std::optional<double> angle_rad;  ///< total signed rotation angle about `axis` (rad), when given
  /// Attitude at start_s; the rate test needs it.
  std::optional<Eigen::Matrix3d> c_b_n_start;
  std::string orientation;      ///< ENU letters of the start attitude when level
};

/// Everything the calibration commands need to know about a recording.
struct Session {
  /// The site; nullopt when the session does not give one (then the calibration
  /// options must: gravity for accelerometers, latitude for what needs Earth rate's direction).
  std::optional<Site> site;
  double sample_rate_hz = 0;    ///< nominal output rate (Hz); 0 = not given
  std::string imu_name;
  std::string procedure;        ///< preset name or file
  /// Nominal (datasheet/factory) scale factor and bias: the default prior.
  std::optional<ImuModel> nominal;
  /// The recording's file(s), relative to the session file's directory (default
  /// "imu.csv"; two for the imu_tk pair, accelerometer file first).
  std::vector<std::string> recording = {"imu.csv"};
  bool recording_given = false;  ///< the file named its recording (then it must be the one calibrated)
  TimeUnit time_unit = TimeUnit::kS;          ///< units of the recording's columns
  ValueUnit gyro_unit = ValueUnit::kCounts;
  ValueUnit accel_unit = ValueUnit::kCounts;
  std::vector<SessionPosition> positions;
  std::vector<SessionRotation> rotations;
  std::vector<std::string> notes;  ///< free text for the reader of the file (templates say what they assumed)
  std::string source;           ///< the file it was read from (for messages), "" when built in memory
};

/// Reads `session.json` (a path to the file or to its directory).
/// Throws Error naming the file and the field on bad content.
Session LoadSession(const std::string& path);
/// Parses the text of a session.json; `file` names it in messages.
Session SessionFromJsonText(const std::string& text, const std::string& file);
/// The JSON text of a session.
std::string ToJson(const Session& s);
/// Writes `session.json` atomically.
void SaveSession(const Session& s, const std::string& file);
/// The recording file(s) of a session read from `path` (file or directory):
/// its `recording` entries relative to the session file's directory. Throws
/// Error naming the session for an entry that is an absolute path (a session
/// folder must stand alone), the session file itself, or a directory.
std::vector<std::string> SessionRecordingFiles(const std::string& path, const Session& s);
/// With recording files given beside a session file (`calibrate FILES
/// --session S`): a session that names its recording must name these files;
/// throws Error naming both otherwise (the field is never ignored).
void CheckSessionNamesRecording(const std::string& session_file, const Session& s,
                                const std::vector<std::string>& files);

/// How to read a session's own recording: strapcal's imu.csv preset
/// (ImuCsvReaderOptions) with the session's units.
ReaderOptions SessionReaderOptions(const Session& s);

/// The window [start_s, end_s] (s) of `w` in `rec`: a sample window
/// [i0, i1) runs from t[i0] to t[i1] (or one interval past the last sample).
/// Throws Error naming `label` when a sample index is outside the recording.
std::pair<double, double> WindowTimes(const Recording& rec, const SessionWindow& w, const std::string& label);
template <typename W>
std::pair<double, double> WindowTimes(const Recording& rec, const W& w) {
  return WindowTimes(rec, static_cast<const SessionWindow&>(w), w.label);
}
/// Sets start_s and end_s of every sample window from the recording's times.
void ResolveWindows(Session* s, const Recording& rec);
/// Checks a resolved session against its recording; throws Error naming the
/// session file and the windows: a window that ends before it starts, one
/// outside the recording (by more than a sample interval), two positions that
/// overlap or are the same window (their samples would count twice), and a
/// `sample_rate_hz` that disagrees with the recording's times by more than 1 %.
void CheckSessionWindows(const Session& s, const Recording& rec);
/// The static test on a session's positions, each less `trim_s` at both ends
/// (docs/session.md): the norm of the per-axis variance of the accelerometer
/// outputs, as the static detector computes it, and of the gyro outputs, over
/// each window; a window whose variance exceeds kNotStaticRatio times the
/// median over the positions holds motion (a slew averaged as a position) and
/// is an Error naming it. Needs 3 positions (a median of fewer says nothing).
inline constexpr double kNotStaticRatio = 100;
void CheckWindowsStatic(const Session& s, const Recording& rec, double trim_s);

}  // namespace strapcal
