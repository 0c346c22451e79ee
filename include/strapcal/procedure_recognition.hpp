#pragma once
/// @file procedure_recognition.hpp
/// Which calibration procedure a recording holds, from what static detection
/// finds: the rests (how many, how close to a body axis the specific force
/// is, which axis is up) and the motions between them (whole turns about one
/// body axis, or general re-orientations). See docs/procedure_recognition.md.
///
/// Procedures:
/// - ferraris: the six faces (each body axis up and down) and whole turns
///   (N x 360 deg) about body axes (Ferraris et al., Sensors and Actuators A
///   46-47, 1995, by hand).
/// - multi-pose: many hand-set poses joined by general motions (Tedaldi et
///   al., ICRA 2014; imu_tk).
/// - six-rest: about six long rests with no turns between them (the paper's
///   six positions of a FOG, docs/theory.md §5.4).
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/position_mean.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// The procedures a recording may hold (CLI --procedure).
enum class RecordedProcedure { kAuto, kFerraris, kMultiPose, kSixRest };
const char* ToString(RecordedProcedure p);  ///< "auto", "ferraris", "multi-pose", "six-rest"
/// Parses the words of ToString; throws UsageError listing them.
RecordedProcedure ParseRecordedProcedure(const std::string& s);

/// What the specific force of one rest says about its attitude.
struct RestFace {
  std::string label;
  int axis = -1;              ///< body axis nearest the specific force (0 x, 1 y, 2 z); -1 beyond the tolerance
  bool up = true;             ///< that axis points up (the specific force along +axis)
  double off_axis_deg = 0;    ///< angle between the specific force and the nearest body axis (deg)
  double duration_s = 0;      ///< (s)
};

/// What the gyros say about one motion between consecutive rests.
struct MotionShape {
  std::string label;                 ///< "rest-rest", e.g. "s01-s02"
  std::size_t from = 0, to = 0;      ///< last sample of the rest before, first of the rest after
  double gravity_change_deg = 0;     ///< angle between the specific-force directions of the two rests (deg)
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< direction of the bias-free gyro integral (body, unit)
  /// |∫(y - b) dt| / ∫|y - b| dt (1): 1 for a turn about one fixed axis, less
  /// when the axis wanders (a turn about two axes at once, a general motion).
  double straightness = 0;
  double body_axis_off_deg = 0;      ///< angle of `axis` to the nearest body axis (deg)
  int body_axis = -1;                ///< that body axis (0 x, 1 y, 2 z)
  std::optional<double> angle_rad;   ///< |∫ rate dt| when the gyro scale is known (rad)
  /// N when the motion is a whole turn (N x 360 deg about one body axis,
  /// back to the same face; N = 1 assumed when the gyro scale is not known),
  /// else 0.
  int whole_turns = 0;
  std::string note;                  ///< why a turn-like motion is not a whole turn ("" otherwise)
};

struct ProcedureRecognitionOptions {
  double axis_tolerance_deg = 10;        ///< a rest is a face when its specific force is this close to a body axis (deg)
  double turn_axis_tolerance_deg = 15;   ///< a whole turn's axis is this close to a body axis (deg)
  double whole_turn_tolerance_deg = 30;  ///< |angle - N x 360| of a whole turn (deg), when the scale is known
  double min_straightness = 0.9;         ///< a turn about one axis has at least this straightness (1)
  /// Gyro output to rad/s (M of rotation_integration.hpp), when known: the
  /// identity for a recording read in physical units, or a prior's.
  std::optional<Eigen::Matrix3d> gyro_scale;
  /// Accelerometer prior (its signs say which axis is up); else the outputs
  /// are taken with positive scale factors.
  std::optional<TriadModel> accel_prior;
  double long_rest_s = 20;               ///< six-rest: the median rest is at least this long (s)
  std::string Validate() const;          ///< empty when valid
};

/// What was recognised, and why.
struct ProcedureRecognition {
  RecordedProcedure procedure = RecordedProcedure::kAuto;  ///< kAuto: not recognised
  std::string reason;                     ///< what decided it (or why nothing fitted)
  std::vector<RestFace> faces;            ///< one per rest, in order
  std::vector<MotionShape> motions;       ///< one per pair of consecutive rests
  int distinct_faces = 0;                 ///< of the six (axis, up) faces (1)
  int aligned_rests = 0;                  ///< rests that are faces (1)
  int whole_turns = 0;                    ///< motions that are whole turns (1)
  std::string BriefReport() const;        ///< one line
};

/// The accelerometers cannot see the start or the end of a turn about the
/// vertical: a rest found by their variance may hold part of it. Each rest
/// is cut down to its longest run of samples whose gyro output (a moving mean
/// over `smooth` samples) stays within `k_sigma` of the rest's median, in
/// units of the gyro noise of that mean (robust: from the median absolute
/// deviation); the means are recomputed. Rests left shorter than
/// `min_samples` are dropped.
std::vector<StaticInterval> TrimToGyroRest(const Recording& rec, const std::vector<StaticInterval>& rests,
                                           int smooth = 11, double k_sigma = 4.0, std::size_t min_samples = 50);

/// Classifies the rests and motions of a recording. Throws Error for fewer
/// than 2 intervals.
ProcedureRecognition RecognizeProcedure(const Recording& rec, const std::vector<StaticInterval>& rests,
                                        const ProcedureRecognitionOptions& options = {});

/// Empty when the recording holds what `procedure` needs, else a message
/// naming what is missing and what to record (ferraris: all six faces, a
/// whole turn about each body axis, turns about one axis; six-rest: at least
/// six rests).
std::string CheckProcedure(const ProcedureRecognition& r, RecordedProcedure procedure);

}  // namespace strapcal
