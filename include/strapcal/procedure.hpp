#pragma once
/// @file procedure.hpp
/// Calibration procedures: an ordered list of static dwells and rotations.
/// Presets reproduce the designs of method.md (§2.5, §2.6, §4.3); a user file
/// (JSON) can list its own.
#include <Eigen/Core>
#include <string>
#include <vector>

namespace strapcal {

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
};

struct Procedure {
  std::string name;
  std::vector<ProcedureStep> steps;
};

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
/// tilted12, polar6, rate. `latitude_deg` is needed by polar6 (Earth's axis);
/// `rate_radps` and `turns` by rate. Throws Error naming the known presets.
Procedure ProcedurePreset(const std::string& name, double latitude_deg, double rate_radps = 0.17453292519943295,
                          double turns = 5);
/// Reads a procedure from a JSON file:
/// {"name": "...", "steps": [{"static": "ENU", "duration_s": 300},
///   {"static": {"quaternion": [w,x,y,z]}}, {"rotate": {"start": "ENU", "axis": "U", "frame": "nav",
///   "rate_deg_s": 10, "turns": 5}}]}
Procedure LoadProcedure(const std::string& file);
/// Parses the text of a procedure file; `file` names it in messages (and gives the default name).
Procedure ProcedureFromJsonText(const std::string& text, const std::string& file);
/// A preset name, or a path to a JSON file.
Procedure ResolveProcedure(const std::string& name_or_file, double latitude_deg);

}  // namespace strapcal
