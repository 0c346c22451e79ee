#include "strapcal/procedure.hpp"

#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/units.hpp"
#include "json_text.hpp"

namespace strapcal {
namespace {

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

// Rotations about North in 45-degree steps from three starts (method.md §2.6).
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

Eigen::Matrix3d ParseAttitude(const nlohmann::json& j, const std::string& where) {
  if (j.is_string()) return OrientationFromLetters(j.get<std::string>());
  if (j.is_object() && j.contains("quaternion")) {
    const auto& q = j["quaternion"];
    if (!q.is_array() || q.size() != 4) throw Error(where + ": \"quaternion\" must be [w, x, y, z]");
    return OrientationFromQuaternion(Eigen::Vector4d(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(),
                                                     q[3].get<double>()));
  }
  if (j.is_object() && j.contains("euler_deg")) {
    const auto& e = j["euler_deg"];
    if (!e.is_array() || e.size() != 3) throw Error(where + ": \"euler_deg\" must be [yaw, pitch, roll] (deg)");
    return OrientationFromEuler(units::DegToRad(e[0].get<double>()), units::DegToRad(e[1].get<double>()),
                                units::DegToRad(e[2].get<double>()));
  }
  throw Error(where + ": expected ENU letters (\"ENU\"), {\"quaternion\": [w,x,y,z]} or {\"euler_deg\": [yaw,pitch,roll]}");
}

}  // namespace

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
  return {"classic6", "best6", "paper-table3", "cube24", "paper24", "tilted12", "polar6", "rate"};
}

Procedure ProcedurePreset(const std::string& name, double latitude_deg, double rate_radps, double turns) {
  if (name == "classic6") {
    Procedure p{name, {}};
    for (int axis = 0; axis < 3; ++axis)
      for (bool up : {true, false}) p.steps.push_back(Static(AxisUpLetters(axis, up)));
    return p;
  }
  if (name == "best6") return FromLetters(name, {"ENU", "ESD", "NUE", "SDE", "UEN", "DES"});
  // Table 3 rows 1, 2, 5, 6 are legible; rows 3-4 were lost. method.md §4.3 completes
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
        st.label = s.value("label", s["static"].is_string() ? s["static"].get<std::string>() : fmt::format("p{:02d}", i));
      } else if (s.contains("rotate")) {
        const auto& r = s["rotate"];
        st.kind = ProcedureStep::Kind::kRotate;
        st.c_b_n = ParseAttitude(r.at("start"), where);
        st.frame = r.value("frame", "nav");
        if (st.frame != "nav" && st.frame != "body") throw Error(where + ": \"frame\" must be \"nav\" or \"body\"");
        const auto& ax = r.at("axis");
        if (ax.is_string()) {
          const std::string a = ax.get<std::string>();
          if (st.frame == "nav") {
            if (a.size() != 1) throw Error(where + ": \"axis\" must be one ENU letter or [x, y, z]");
            st.axis = EnuAxis(a[0]);
          } else {
            const std::string names = "xyz";
            if (a.size() != 1 || names.find(a[0]) == std::string::npos)
              throw Error(where + ": body \"axis\" must be x, y, z or [x, y, z]");
            st.axis = Eigen::Vector3d::Unit(static_cast<int>(names.find(a[0])));
          }
        } else {
          st.axis = Eigen::Vector3d(ax.at(0).get<double>(), ax.at(1).get<double>(), ax.at(2).get<double>());
          if (!(st.axis.norm() > 0)) throw Error(where + ": \"axis\" is zero");
          st.axis.normalize();
        }
        st.rate_radps = units::DegToRad(r.at("rate_deg_s").get<double>());
        st.turns = r.at("turns").get<double>();
        if (!(std::abs(st.rate_radps) > 0) || !(st.turns > 0))
          throw Error(where + ": \"rate_deg_s\" must be non-zero and \"turns\" positive");
        st.label = s.value("label", fmt::format("r{:02d}", i));
      } else {
        throw Error(where + ": expected a \"static\" or a \"rotate\" step");
      }
      st.duration_s = s.value("duration_s", 0.0);
      if (!(st.duration_s >= 0)) throw Error(fmt::format("{}: duration_s = {} (s); expected >= 0", where, st.duration_s));
      p.steps.push_back(st);
    } catch (const nlohmann::json::exception& e) {
      throw Error(fmt::format("{}: {}", where, e.what()));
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
