#pragma once
/// @file session.hpp
/// A calibration session: the site, the procedure that was run (static
/// positions and rotations with their time windows) and the IMU's nominal
/// values. Read from and written to `session.json`.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// A static dwell of the procedure.
struct SessionPosition {
  std::string label;            ///< e.g. "ENU", "p07"
  std::string orientation;      ///< ENU letters when level, else "" (then the quaternion serves)
  Eigen::Matrix3d c_b_n = Eigen::Matrix3d::Identity();  ///< commanded body-to-ENU DCM
  double start_s = 0, end_s = 0;  ///< dwell window (s)
};

/// A constant-rate rotation of the procedure. `start_s`..`end_s` spans the
/// constant-rate part only (acceleration and deceleration excluded).
struct SessionRotation {
  std::string label;
  std::string frame = "nav";    ///< "nav": axis in ENU; "body": axis in the body frame
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< unit rotation axis
  double rate_radps = 0;        ///< signed rate about `axis` (rad/s)
  double turns = 0;             ///< number of turns at constant rate (may be fractional)
  Eigen::Matrix3d c_b_n_start = Eigen::Matrix3d::Identity();  ///< attitude at start_s
  std::string orientation;      ///< ENU letters of the start attitude when level
  double start_s = 0, end_s = 0;
};

/// Everything the calibration commands need to know about a recording.
struct Session {
  Site site;
  double sample_rate_hz = 0;    ///< nominal output rate (Hz)
  std::string imu_name;
  std::string procedure;        ///< preset name or file
  /// Nominal (datasheet/factory) scale factor and bias: the default prior.
  ImuModel nominal;
  std::vector<SessionPosition> positions;
  std::vector<SessionRotation> rotations;
};

/// Reads `session.json` (a path to the file or to its directory).
/// Throws Error naming the file and the field on bad content.
Session LoadSession(const std::string& path);
/// Parses the text of a session.json; `file` names it in messages.
Session SessionFromJsonText(const std::string& text, const std::string& file);
/// Writes `session.json` atomically.
void SaveSession(const Session& s, const std::string& file);

}  // namespace strapcal
