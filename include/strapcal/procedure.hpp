#pragma once
/// @file procedure.hpp
/// Calibration procedures: an ordered list of static dwells and rotations.
/// Presets reproduce the designs of docs/theory.md (§2.4, §5.4, §8.2, §8.3); a user file
/// (JSON) can list its own.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace strapcal {

/// The fastest rotation a procedure may command (deg/s): a rate table or a
/// gyro range beyond it does not exist (a bound, so 1e300 is an error).
inline constexpr double kMaxTableRateDegS = 1e4;

/// How a static step is reached from the step before: a turn about one axis
/// through a given angle in a given time, as a two-axis table or a hand would
/// turn it. Without one, the simulator slews along the shortest rotation.
struct ProcedureTurn {
  std::string frame = "body";  ///< "body": axis fixed in the body; "nav": axis in ENU
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< unit axis
  double angle_rad = 0;        ///< signed turn angle (rad), right hand about `axis`
  double duration_s = 0;       ///< time of the turn (s), > 0
  /// Rate profile: "trapezoid" (table: ramps of `ramp_s`, constant rate between)
  /// or "bell" (hand: minimum-jerk angle, rate zero at both ends).
  std::string profile = "trapezoid";
  double ramp_s = 0.5;         ///< trapezoid: rate ramp at each end (s)
  // Imperfections, drawn by the simulator from its seed (0 = a perfect turn).
  double angle_error_deg = 0;  ///< 1-sigma per axis of the small rotation by which the turn misses (deg); 0: --placement-error-deg
  double wobble_deg = 0;       ///< amplitude of the wobble about the body axes during the turn (deg)
  double rate_irregularity = 0;  ///< relative ripple of the rate during the turn (1), in [0, 0.9]
  double lift_m = 0;           ///< height by which the body is lifted and put down during the turn (m)
  /// The miss is about the vertical only: a box put back down on its face
  /// ends level, turned by a little (the ferraris preset).
  bool heading_only = false;
};

/// One step of a procedure.
struct ProcedureStep {
  enum class Kind { kStatic, kRotate };
  Kind kind = Kind::kStatic;
  std::string label;
  /// Commanded attitude C_b^n at the start of the step (static: the whole step).
  Eigen::Matrix3d c_b_n = Eigen::Matrix3d::Identity();
  double duration_s = 0;    ///< static dwell (s); 0 means "use the --dwell default"
  // Rotations: constant rate about a fixed axis.
  std::string frame = "nav";  ///< "nav" (axis in ENU) or "body"
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double rate_radps = 0;      ///< signed rate (rad/s)
  double turns = 0;           ///< turns at constant rate (1)
  /// Static steps: how the simulator reaches this position from the step
  /// before (which must be static); c_b_n is then that attitude turned.
  std::optional<ProcedureTurn> turn;
};

struct Procedure {
  std::string name;
  std::vector<ProcedureStep> steps;
};

/// Empty when the turn is valid, else what is wrong with its unit.
std::string ValidateTurn(const ProcedureTurn& t);
/// ENU letters of the level attitude with body axis `axis` (0 x, 1 y, 2 z) up
/// (or down): the attitudes of the classic six-position test, "UNW", "DNE",
/// "NUE", "EDN", "ENU", "NED" (x up, x down, y up, ...). Preset "classic6" is
/// these six in this order.
const char* AxisUpLetters(int axis, bool up);

/// The commanded attitudes C_b^n of a procedure's static steps, in order.
std::vector<Eigen::Matrix3d> StaticAttitudes(const Procedure& p);

/// Names of the built-in presets, for messages and --help.
std::vector<std::string> ProcedurePresetNames();
/// A preset by name: classic6, best6, paper-table3, cube24, paper24,
/// tilted12, polar6, rate, sys19, hand-sequence, ferraris (six faces and a whole turn about each
/// body axis by hand), multi-pose (36 hand-set poses, general motions), six-rest (six FOG
/// positions, best6's attitudes, with 120 s rests). `latitude_deg` is needed by polar6 (Earth's axis);
/// `rate_radps` and `turns` by rate. Throws Error naming the known presets.
Procedure ProcedurePreset(const std::string& name, double latitude_deg, double rate_radps = 0.17453292519943295,
                          double turns = 5);
/// Reads a procedure from a JSON file:
/// {"name": "...", "steps": [{"static": "ENU", "duration_s": 300},
///   {"static": {"quaternion": [w,x,y,z]}}, {"rotate": {"start": "ENU", "axis": "U", "frame": "nav",
///   "rate_deg_s": 10, "turns": 5}},
///   {"turn": {"axis": "y", "frame": "body", "angle_deg": 90, "duration_s": 9}, "duration_s": 20}]}
/// A "turn" step is a static position reached from the static step before it
/// by that turn (optional "profile", "ramp_s", "angle_error_deg", "wobble_deg",
/// "rate_irregularity", "lift_m" as in ProcedureTurn).
Procedure LoadProcedure(const std::string& file);
/// Parses the text of a procedure file; `file` names it in messages (and gives the default name).
Procedure ProcedureFromJsonText(const std::string& text, const std::string& file);
/// A preset name, or a path to a JSON file.
Procedure ResolveProcedure(const std::string& name_or_file, double latitude_deg);

}  // namespace strapcal
