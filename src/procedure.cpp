#include "strapcal/procedure.hpp"

#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/units.hpp"
#include "json_text.hpp"

namespace strapcal {
namespace {

// Field readers of procedure files: a missing or mistyped field is an Error
// naming it, what was expected and what was found (never the JSON library's text).
std::string Found(const nlohmann::json& v) {
  return fmt::format("{} {}", v.type_name(), Printable(v.dump(), 40));
}
double NumField(const nlohmann::json& o, const char* key, const std::string& where) {
  if (!o.is_object() || !o.contains(key)) throw Error(fmt::format("{}: \"{}\" is missing; expected a number", where, key));
  const auto& v = o[key];
  if (!v.is_number()) throw Error(fmt::format("{}: \"{}\": expected a number, found {}", where, key, Found(v)));
  return v.get<double>();
}
double NumOr(const nlohmann::json& o, const char* key, double fallback, const std::string& where) {
  return o.is_object() && o.contains(key) ? NumField(o, key, where) : fallback;
}
std::string StrOr(const nlohmann::json& o, const char* key, const std::string& fallback, const std::string& where) {
  if (!o.is_object() || !o.contains(key)) return fallback;
  const auto& v = o[key];
  if (!v.is_string()) throw Error(fmt::format("{}: \"{}\": expected a string, found {}", where, key, Found(v)));
  return v.get<std::string>();
}
bool BoolOr(const nlohmann::json& o, const char* key, bool fallback, const std::string& where) {
  if (!o.is_object() || !o.contains(key)) return fallback;
  const auto& v = o[key];
  if (!v.is_boolean()) throw Error(fmt::format("{}: \"{}\": expected true or false, found {}", where, key, Found(v)));
  return v.get<bool>();
}
const nlohmann::json& Field(const nlohmann::json& o, const char* key, const std::string& where) {
  if (!o.is_object() || !o.contains(key)) throw Error(fmt::format("{}: \"{}\" is missing", where, key));
  return o[key];
}
// Element i of an array of n numbers named `name`.
double NumElem(const nlohmann::json& a, std::size_t n, std::size_t i, const char* name, const std::string& where) {
  if (!a.is_array() || a.size() != n)
    throw Error(fmt::format("{}: \"{}\": expected an array of {} numbers, found {}", where, name, n, Found(a)));
  if (!a[i].is_number())
    throw Error(fmt::format("{}: \"{}\"[{}]: expected a number, found {}", where, name, i, Found(a[i])));
  return a[i].get<double>();
}

ProcedureStep Static(const std::string& letters) {
  ProcedureStep s;
  s.label = letters;
  s.c_b_n = OrientationFromLetters(letters);
  return s;
}

ProcedureStep StaticAt(const std::string& label, const Eigen::Matrix3d& c) {
  ProcedureStep s;
  s.label = label;
  s.c_b_n = c;
  return s;
}

Procedure FromLetters(const std::string& name, const std::vector<std::string>& list) {
  Procedure p{name, {}};
  for (const auto& l : list) p.steps.push_back(Static(l));
  return p;
}

// Rotations about North in 45-degree steps from three starts (docs/theory.md §8.2).
Procedure Paper24() {
  Procedure p{"paper24", {}};
  const char* starts[3] = {"UNW", "WUN", "NWU"};
  int n = 0;
  for (const char* s : starts)
    for (int k = 0; k < 8; ++k) {
      const Eigen::Matrix3d c = RotateAboutNavAxis(OrientationFromLetters(s), Eigen::Vector3d::UnitY(), k * units::kPi / 4);
      const auto letters = LettersFromOrientation(c, 1e-9);
      p.steps.push_back(StaticAt(letters ? *letters : fmt::format("p{:02d}", n + 1), c));
      ++n;
    }
  return p;
}

// Each body axis along +- the Earth's rotation axis (North, elevated by the latitude).
Procedure Polar6(double latitude_deg) {
  Procedure p{"polar6", {}};
  const double lat = units::DegToRad(latitude_deg);
  // Polar axis in ENU and a rotation that takes the body z axis onto it.
  const char* base[6] = {"NWU", "NED", "UNW", "DNE", "WUN", "EDN"};  // z, -z, x, -x, y, -y up
  const char* names[6] = {"+z-polar", "-z-polar", "+x-polar", "-x-polar", "+y-polar", "-y-polar"};
  for (int i = 0; i < 6; ++i) {
    // Tilt the up axis toward North by (90 - lat) about East: up -> polar axis.
    const Eigen::Matrix3d c = RotateAboutNavAxis(OrientationFromLetters(base[i]), Eigen::Vector3d::UnitX(),
                                                 -(units::kPi / 2 - lat));
    p.steps.push_back(StaticAt(names[i], c));
  }
  return p;
}

Procedure Tilted12() {
  Procedure p{"tilted12", {}};
  for (int axis = 0; axis < 3; ++axis)
    for (bool up : {true, false}) p.steps.push_back(Static(AxisUpLetters(axis, up)));
  const char* bases[3] = {"UNW", "WUN", "NWU"};
  const int angles[2] = {45, -45};
  for (const char* b : bases)
    for (int a : angles)
      p.steps.push_back(StaticAt(fmt::format("{}{:+d}N", b, a),
                                 RotateAboutNavAxis(OrientationFromLetters(b), Eigen::Vector3d::UnitY(),
                                                    units::DegToRad(a))));
  return p;
}

Procedure RateTest(double rate, double turns) {
  Procedure p{"rate", {}};
  const char* attitudes[3] = {"ENU", "NUE", "UNW"};  // z, y, x up (paper section 4.1)
  for (const char* a : attitudes) {
    ProcedureStep st = Static(a);
    p.steps.push_back(st);
    for (int sign : {+1, -1}) {
      ProcedureStep r;
      r.kind = ProcedureStep::Kind::kRotate;
      r.label = fmt::format("{}{}", a, sign > 0 ? "+w" : "-w");
      r.c_b_n = OrientationFromLetters(a);
      r.frame = "nav";
      r.axis = Eigen::Vector3d::UnitZ();
      r.rate_radps = sign * rate;
      r.turns = turns;
      p.steps.push_back(r);
    }
  }
  return p;
}

// The attitude a turn leads to from `c` (commanded, no imperfection).
Eigen::Matrix3d Turned(const Eigen::Matrix3d& c, const ProcedureTurn& t) {
  return t.frame == "body" ? RotateAboutBodyAxis(c, t.axis, t.angle_rad) : RotateAboutNavAxis(c, t.axis, t.angle_rad);
}

// The 18 turns of the 19-position systematic calibration scheme (body axis,
// deg), from x Up, y East, z North: each axis in turn is the rotation axis of
// three +90 and three -90 turns (z split 1 + 2 / 3), every rotation axis
// horizontal (East or North) when it turns. After PSINS imupos19.m (Yan
// Gongmin, after Xie Bo, JCIT 2011); see docs/simulator.md.
struct SysTurn {
  int axis;
  double deg;
};
constexpr SysTurn kSys19Turns[18] = {{1, 90},  {1, 90},  {1, 90},  {1, -90}, {1, -90}, {1, -90},
                                     {2, 90},  {0, 90},  {0, 90},  {0, 90},  {0, -90}, {0, -90},
                                     {0, -90}, {2, 90},  {2, 90},  {2, -90}, {2, -90}, {2, -90}};

Procedure Sys19() {
  Procedure p{"sys19", {}};
  ProcedureStep s = Static("UEN");
  s.label = "p01-UEN";
  s.duration_s = 70;  // alignment rest
  p.steps.push_back(s);
  for (int i = 0; i < 18; ++i) {
    ProcedureTurn t;
    t.frame = "body";
    t.axis = Eigen::Vector3d::Unit(kSys19Turns[i].axis);
    t.angle_rad = units::DegToRad(kSys19Turns[i].deg);
    t.duration_s = 9;  // 10 deg/s
    t.profile = "trapezoid";
    t.ramp_s = 0.5;
    ProcedureStep st;
    st.c_b_n = Turned(p.steps.back().c_b_n, t);
    st.turn = t;
    st.duration_s = 20;
    st.label = fmt::format("p{:02d}-{}", i + 2, LettersFromOrientation(st.c_b_n, 1e-6).value_or("?"));
    p.steps.push_back(st);
  }
  return p;
}

// The same turns by hand: bell-shaped rate, 2.5-4 s per turn, rests of 10-30 s,
// turns that miss by about 1.5 deg, a wobble and a lift of a few cm.
Procedure HandSequence() {
  Procedure p{"hand-sequence", {}};
  constexpr double kRest[18] = {15, 22, 12, 27, 18, 10, 25, 14, 30, 20, 11, 24, 16, 28, 13, 21, 19, 26};
  constexpr double kTurn[18] = {3, 2.5, 3.5, 3, 4, 2.5, 3, 3.5, 2.5, 4, 3, 3, 2.5, 3.5, 3, 4, 2.5, 3};
  ProcedureStep s = Static("UEN");
  s.label = "p01-UEN";
  s.duration_s = 30;
  p.steps.push_back(s);
  for (int i = 0; i < 18; ++i) {
    ProcedureTurn t;
    t.frame = "body";
    t.axis = Eigen::Vector3d::Unit(kSys19Turns[i].axis);
    t.angle_rad = units::DegToRad(kSys19Turns[i].deg);
    t.duration_s = kTurn[i];
    t.profile = "bell";
    t.angle_error_deg = 1.5;
    t.wobble_deg = 0.5;
    t.rate_irregularity = 0.3;
    t.lift_m = 0.05;
    ProcedureStep st;
    st.c_b_n = Turned(p.steps.back().c_b_n, t);
    st.turn = t;
    st.duration_s = kRest[i];
    st.label = fmt::format("p{:02d}-{}", i + 2, LettersFromOrientation(st.c_b_n, 1e-6).value_or("?"));
    p.steps.push_back(st);
  }
  return p;
}

// Ferraris et al. (1995) by hand: the six faces, and one whole turn about
// each body axis while that axis is up (a hand's rate profile: bell-shaped,
// uneven, wobbling by a degree about the other axes, ending within a few
// tenths of a degree of where it began). Rests of 8 s: about 100 s in all.
Procedure Ferraris() {
  Procedure p{"ferraris", {}};
  constexpr double kRest = 8;
  for (int axis : {2, 0, 1}) {
    ProcedureStep up = Static(AxisUpLetters(axis, true));
    up.label = fmt::format("{}up", "xyz"[axis]);
    up.duration_s = kRest;
    p.steps.push_back(up);
    ProcedureTurn t;
    t.frame = "body";
    t.axis = Eigen::Vector3d::Unit(axis);
    t.angle_rad = 2 * units::kPi;
    t.duration_s = 6;
    t.profile = "bell";
    t.angle_error_deg = 0.1;
    t.heading_only = true;
    t.wobble_deg = 1.0;
    t.rate_irregularity = 0.3;
    ProcedureStep turned = up;
    turned.turn = t;
    turned.label = fmt::format("{}up-turned", "xyz"[axis]);
    p.steps.push_back(turned);
    ProcedureStep down = Static(AxisUpLetters(axis, false));
    down.label = fmt::format("{}down", "xyz"[axis]);
    down.duration_s = kRest;
    p.steps.push_back(down);
  }
  return p;
}

// imu_tk's procedure: poses set by hand, each reached by a general motion
// (a bell-shaped turn about an arbitrary axis, with wobble), 36 rests of 4 s.
// The axes and angles come from a fixed generator, not the simulation seed.
Procedure MultiPose() {
  Procedure p{"multi-pose", {}};
  Rng g(0x6d756c7469ULL);
  ProcedureStep s = Static("ENU");
  s.label = "p01";
  s.duration_s = 10;  // first rest longer: the bias
  p.steps.push_back(s);
  for (int i = 1; i < 36; ++i) {
    ProcedureTurn t;
    t.frame = "body";
    // Named draws, z first: argument order is unspecified (g++ and clang differ); this keeps g++'s.
    const double az = g.Gaussian(), ay = g.Gaussian(), ax = g.Gaussian();
    Eigen::Vector3d a(ax, ay, az);
    t.axis = a.normalized();
    t.angle_rad = units::DegToRad(60 + 90 * g.Uniform()) * (g.Uniform() < 0.5 ? -1 : 1);
    t.duration_s = 1.5 + 1.5 * g.Uniform();
    t.profile = "bell";
    t.angle_error_deg = 2.0;
    t.wobble_deg = 2.0;
    t.rate_irregularity = 0.3;
    ProcedureStep st;
    st.c_b_n = Turned(p.steps.back().c_b_n, t);
    st.turn = t;
    st.duration_s = 4;
    st.label = fmt::format("p{:02d}", i + 1);
    p.steps.push_back(st);
  }
  return p;
}

// Six positions as a FOG user records them by hand for the paper's method:
// long quiet rests of 120 s, slow moves, nothing recorded as a turn. The
// attitudes are best6's: paper-table3's legible rows never put z down, which
// leaves the m6 accelerometer design singular.
Procedure SixRest() {
  Procedure p = FromLetters("six-rest", {"ENU", "ESD", "NUE", "SDE", "UEN", "DES"});
  for (auto& st : p.steps) st.duration_s = 120;
  return p;
}

// A rotation axis of a procedure file: one ENU letter (frame "nav"), x/y/z (frame "body"), or a
// vector [x, y, z] (normalized). `what` names the step in messages ("turn " or "").
Eigen::Vector3d ParseAxis(const nlohmann::json& ax, const std::string& frame, const std::string& where,
                          const std::string& what) {
  if (ax.is_string()) {
    const std::string a = ax.get<std::string>();
    if (frame == "nav") {
      if (a.size() != 1) throw Error(where + ": " + what + "\"axis\" must be one ENU letter or [x, y, z]");
      return EnuAxis(a[0]);
    }
    const std::string names = "xyz";
    if (a.size() != 1 || names.find(a[0]) == std::string::npos)
      throw Error(where + ": body " + what + "\"axis\" must be x, y, z or [x, y, z]");
    return Eigen::Vector3d::Unit(static_cast<int>(names.find(a[0])));
  }
  const char* axis_name = what.empty() ? "axis" : "turn axis";
  Eigen::Vector3d v(NumElem(ax, 3, 0, axis_name, where), NumElem(ax, 3, 1, axis_name, where),
                    NumElem(ax, 3, 2, axis_name, where));
  if (!(v.norm() > 0) || !v.allFinite()) throw Error(where + ": " + what + "\"axis\" is zero");
  return v.normalized();
}

ProcedureTurn ParseTurn(const nlohmann::json& r, const std::string& where) {
  ProcedureTurn t;
  t.frame = StrOr(r, "frame", "body", where);
  if (t.frame != "nav" && t.frame != "body") throw Error(where + ": turn \"frame\" must be \"nav\" or \"body\"");
  t.axis = ParseAxis(Field(r, "axis", where), t.frame, where, "turn ");
  t.angle_rad = units::DegToRad(NumField(r, "angle_deg", where));
  t.duration_s = NumField(r, "duration_s", where);
  t.profile = StrOr(r, "profile", "trapezoid", where);
  t.ramp_s = NumOr(r, "ramp_s", 0.5, where);
  t.angle_error_deg = NumOr(r, "angle_error_deg", 0.0, where);
  t.heading_only = BoolOr(r, "heading_only", false, where);
  t.wobble_deg = NumOr(r, "wobble_deg", 0.0, where);
  t.rate_irregularity = NumOr(r, "rate_irregularity", 0.0, where);
  t.lift_m = NumOr(r, "lift_m", 0.0, where);
  if (const std::string bad = ValidateTurn(t); !bad.empty()) throw Error(where + ": " + bad);
  return t;
}

Eigen::Matrix3d ParseAttitude(const nlohmann::json& j, const std::string& where) {
  if (j.is_string()) return OrientationFromLetters(j.get<std::string>());
  if (j.is_object() && j.contains("quaternion")) {
    const auto& q = j["quaternion"];
    if (!q.is_array() || q.size() != 4) throw Error(where + ": \"quaternion\" must be [w, x, y, z]");
    return OrientationFromQuaternion(Eigen::Vector4d(NumElem(q, 4, 0, "quaternion", where), NumElem(q, 4, 1, "quaternion", where),
                                                     NumElem(q, 4, 2, "quaternion", where), NumElem(q, 4, 3, "quaternion", where)));
  }
  if (j.is_object() && j.contains("euler_deg")) {
    const auto& e = j["euler_deg"];
    if (!e.is_array() || e.size() != 3) throw Error(where + ": \"euler_deg\" must be [yaw, pitch, roll] (deg)");
    return OrientationFromEuler(units::DegToRad(NumElem(e, 3, 0, "euler_deg", where)),
                                units::DegToRad(NumElem(e, 3, 1, "euler_deg", where)),
                                units::DegToRad(NumElem(e, 3, 2, "euler_deg", where)));
  }
  throw Error(where + ": expected ENU letters (\"ENU\"), {\"quaternion\": [w,x,y,z]} or {\"euler_deg\": [yaw,pitch,roll]}");
}

}  // namespace

std::string ValidateTurn(const ProcedureTurn& t) {
  if (t.frame != "nav" && t.frame != "body")
    return fmt::format("turn frame \"{}\"; expected \"nav\" or \"body\"", t.frame);
  if (!t.axis.allFinite() || std::abs(t.axis.norm() - 1.0) > 1e-9) return "turn axis must be a unit vector";
  if (!std::isfinite(t.angle_rad) || t.angle_rad == 0.0 || std::abs(units::RadToDeg(t.angle_rad)) > 3600)
    return fmt::format("turn angle = {:g} (deg); expected a non-zero angle of at most 3600 (ten turns)",
                       units::RadToDeg(t.angle_rad));
  if (!(t.duration_s > 0) || !(t.duration_s <= 1e6))
    return fmt::format("turn duration_s = {:g} (s); expected > 0 and at most 1e6", t.duration_s);
  if (t.profile != "trapezoid" && t.profile != "bell")
    return fmt::format("turn profile \"{}\"; expected \"trapezoid\" or \"bell\"", t.profile);
  if (t.profile == "trapezoid" && (!(t.ramp_s > 0) || 2.0 * t.ramp_s > t.duration_s))
    return fmt::format("turn ramp_s = {} (s); expected 0 < ramp_s <= duration_s / 2 = {}", t.ramp_s, t.duration_s / 2);
  if (!(t.angle_error_deg >= 0) || t.angle_error_deg > 30)
    return fmt::format("turn angle_error_deg = {} (deg); expected 0 to 30", t.angle_error_deg);
  if (!(t.wobble_deg >= 0) || t.wobble_deg > 10)
    return fmt::format("turn wobble_deg = {} (deg); expected 0 to 10", t.wobble_deg);
  if (!(t.rate_irregularity >= 0) || t.rate_irregularity > 0.9)
    return fmt::format("turn rate_irregularity = {} (1); expected 0 to 0.9", t.rate_irregularity);
  if (!(t.lift_m >= 0) || t.lift_m > 2) return fmt::format("turn lift_m = {} (m); expected 0 to 2", t.lift_m);
  return "";
}

const char* AxisUpLetters(int axis, bool up) {
  static const char* kUp[3] = {"UNW", "NUE", "ENU"};
  static const char* kDown[3] = {"DNE", "EDN", "NED"};
  return (up ? kUp : kDown)[axis];
}

std::vector<Eigen::Matrix3d> StaticAttitudes(const Procedure& p) {
  std::vector<Eigen::Matrix3d> out;
  for (const ProcedureStep& s : p.steps)
    if (s.kind == ProcedureStep::Kind::kStatic) out.push_back(s.c_b_n);
  return out;
}

std::vector<std::string> ProcedurePresetNames() {
  return {"classic6", "best6", "paper-table3", "cube24", "paper24", "tilted12", "polar6", "rate", "sys19",
          "hand-sequence", "ferraris", "multi-pose", "six-rest"};
}

Procedure ProcedurePreset(const std::string& name, double latitude_deg, double rate_radps, double turns) {
  if (name == "classic6") {
    Procedure p{name, {}};
    for (int axis = 0; axis < 3; ++axis)
      for (bool up : {true, false}) p.steps.push_back(Static(AxisUpLetters(axis, up)));
    return p;
  }
  if (name == "best6") return FromLetters(name, {"ENU", "ESD", "NUE", "SDE", "UEN", "DES"});
  // Table 3 rows 1, 2, 5, 6 are legible; rows 3-4 were lost. docs/theory.md §5.4 completes
  // them with SDE and DES (the best level completion found there).
  if (name == "paper-table3") return FromLetters(name, {"ENU", "UNW", "SDE", "DES", "NWU", "NUE"});
  if (name == "cube24") {
    Procedure p{name, {}};
    const std::string L = "EWNSUD";
    for (char a : L)
      for (char b : L)
        for (char c : L) {
          const std::string s{a, b, c};
          try {
            p.steps.push_back(Static(s));
          } catch (const Error&) {
          }
        }
    return p;
  }
  if (name == "paper24") return Paper24();
  if (name == "tilted12") return Tilted12();
  if (name == "polar6") return Polar6(latitude_deg);
  if (name == "sys19") return Sys19();
  if (name == "hand-sequence") return HandSequence();
  if (name == "ferraris") return Ferraris();
  if (name == "multi-pose") return MultiPose();
  if (name == "six-rest") return SixRest();
  if (name == "rate") {
    if (!(rate_radps > 0) || !(turns >= 1))
      throw Error(fmt::format("rate procedure: rate {} rad/s and turns {} must be positive, turns >= 1", rate_radps, turns));
    return RateTest(rate_radps, turns);
  }
  std::string known;
  for (const auto& n : ProcedurePresetNames()) known += (known.empty() ? "" : ", ") + n;
  throw UsageError(fmt::format("unknown procedure \"{}\"; expected one of {} or a JSON file", name, known));
}

Procedure LoadProcedure(const std::string& file) { return ProcedureFromJsonText(ReadFile(file), file); }

Procedure ProcedureFromJsonText(const std::string& text, const std::string& file) {
  const nlohmann::json j = json_text::Parse(text, file);
  if (!j.is_object()) throw Error(file + ": expected a JSON object {\"name\": ..., \"steps\": [...]}");
  Procedure p;
  if (j.contains("name") && !j["name"].is_string()) throw Error(file + ": \"name\" must be a string");
  p.name = j.value("name", std::filesystem::path(file).stem().string());
  if (!j.contains("steps") || !j["steps"].is_array() || j["steps"].empty())
    throw Error(file + ": expected a non-empty \"steps\" list");
  int i = 0;
  for (const auto& s : j["steps"]) {
    const std::string where = fmt::format("{}: steps[{}]", file, i++);
    try {
      ProcedureStep st;
      if (s.contains("static")) {
        st.c_b_n = ParseAttitude(s["static"], where);
        st.label = StrOr(s, "label", s["static"].is_string() ? s["static"].get<std::string>() : fmt::format("p{:02d}", i), where);
      } else if (s.contains("rotate")) {
        const auto& r = s["rotate"];
        st.kind = ProcedureStep::Kind::kRotate;
        st.c_b_n = ParseAttitude(Field(r, "start", where), where);
        st.frame = StrOr(r, "frame", "nav", where);
        if (st.frame != "nav" && st.frame != "body") throw Error(where + ": \"frame\" must be \"nav\" or \"body\"");
        st.axis = ParseAxis(Field(r, "axis", where), st.frame, where, "");
        st.rate_radps = units::DegToRad(NumField(r, "rate_deg_s", where));
        st.turns = NumField(r, "turns", where);
        if (!(std::abs(st.rate_radps) > 0) || !(st.turns > 0))
          throw Error(where + ": \"rate_deg_s\" must be non-zero and \"turns\" positive");
        if (!(std::abs(units::RadToDeg(st.rate_radps)) <= kMaxTableRateDegS))
          throw Error(fmt::format("{}: \"rate_deg_s\" = {:g} (deg/s); expected at most {:g} in magnitude (no table or "
                                  "gyro reaches more)", where, units::RadToDeg(st.rate_radps), kMaxTableRateDegS));
        st.label = StrOr(s, "label", fmt::format("r{:02d}", i), where);
      } else if (s.contains("turn")) {
        if (p.steps.empty() || p.steps.back().kind != ProcedureStep::Kind::kStatic)
          throw Error(where + ": a \"turn\" step must follow a static (or turn) step, whose attitude it turns");
        const ProcedureTurn t = ParseTurn(s["turn"], where);
        st.c_b_n = Turned(p.steps.back().c_b_n, t);
        st.turn = t;
        st.label = StrOr(s, "label", LettersFromOrientation(st.c_b_n, 1e-6).value_or(fmt::format("p{:02d}", i)), where);
      } else {
        throw Error(where + ": expected a \"static\", \"rotate\" or \"turn\" step");
      }
      st.duration_s = NumOr(s, "duration_s", 0.0, where);
      if (!(st.duration_s >= 0)) throw Error(fmt::format("{}: duration_s = {} (s); expected >= 0", where, st.duration_s));
      p.steps.push_back(st);
    } catch (const nlohmann::json::exception&) {  // a field the readers above do not cover: name the step, not the library
      throw Error(fmt::format("{}: a field has the wrong type or is missing", where));
    } catch (const Error& e) {
      if (std::string(e.what()).rfind(file, 0) == 0) throw;
      throw Error(fmt::format("{}: {}", where, e.what()));
    }
  }
  return p;
}

Procedure ResolveProcedure(const std::string& name_or_file, double latitude_deg) {
  if (std::filesystem::exists(name_or_file) && !std::filesystem::is_directory(name_or_file))
    return LoadProcedure(name_or_file);
  return ProcedurePreset(name_or_file, latitude_deg);
}

}  // namespace strapcal
