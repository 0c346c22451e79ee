#include "strapcal/session.hpp"

#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/orientation.hpp"

namespace strapcal {
namespace {

nlohmann::json J(const Eigen::Vector3d& v) { return {v(0), v(1), v(2)}; }

nlohmann::json Attitude(const std::string& letters, const Eigen::Matrix3d& c) {
  if (!letters.empty()) return letters;
  const Eigen::Vector4d q = QuaternionFromOrientation(c);
  return {{"quaternion", {q(0), q(1), q(2), q(3)}}};
}

Eigen::Matrix3d ParseAttitude(const nlohmann::json& j, const std::string& where, std::string* letters) {
  if (j.is_string()) {
    *letters = j.get<std::string>();
    try {
      return OrientationFromLetters(*letters);
    } catch (const Error& e) {
      throw Error(where + ": " + e.what());
    }
  }
  if (j.is_object() && j.contains("quaternion") && j["quaternion"].is_array() && j["quaternion"].size() == 4) {
    const auto& q = j["quaternion"];
    letters->clear();
    try {
      return OrientationFromQuaternion(
          Eigen::Vector4d(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()));
    } catch (const Error& e) {
      throw Error(where + ": " + e.what());
    }
  }
  throw Error(where + ": expected ENU letters or {\"quaternion\": [w, x, y, z]}");
}

double Num(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) throw Error(fmt::format("{}: missing \"{}\"", where, key));
  if (!j[key].is_number()) throw Error(fmt::format("{}.{}: expected a number, got {}", where, key, j[key].dump()));
  return j[key].get<double>();
}

}  // namespace

void SaveSession(const Session& s, const std::string& file) {
  nlohmann::json j;
  j["format"] = "strapcal-session";
  j["version"] = 1;
  j["imu"] = s.imu_name;
  j["procedure"] = s.procedure;
  j["site"] = {{"latitude_deg", s.site.latitude_deg},
               {"height_m", s.site.height_m},
               {"gravity_mps2", s.site.gravity_mps2},
               {"gravity_measured", s.site.gravity_measured},
               {"earth_rate_radps", s.site.earth_rate_radps}};
  j["sample_rate_hz"] = s.sample_rate_hz;
  j["recording"] = "imu.csv";
  j["units"] = {{"time", "s"}, {"gyro", "counts"}, {"accel", "counts"}};
  j["nominal"] = {{"gyro", nlohmann::json::parse(TriadToJson(s.nominal.gyro))},
                  {"accel", nlohmann::json::parse(TriadToJson(s.nominal.accel))}};
  nlohmann::json pos = nlohmann::json::array();
  for (const auto& p : s.positions)
    pos.push_back({{"label", p.label}, {"orientation", Attitude(p.orientation, p.c_b_n)}, {"start_s", p.start_s},
                   {"end_s", p.end_s}});
  j["positions"] = pos;
  nlohmann::json rot = nlohmann::json::array();
  for (const auto& r : s.rotations)
    rot.push_back({{"label", r.label}, {"frame", r.frame}, {"axis", J(r.axis)}, {"rate_radps", r.rate_radps},
                   {"turns", r.turns}, {"start_orientation", Attitude(r.orientation, r.c_b_n_start)},
                   {"start_s", r.start_s}, {"end_s", r.end_s}});
  j["rotations"] = rot;
  WriteFileAtomic(file, j.dump(2) + "\n");
}

Session LoadSession(const std::string& path) {
  namespace fs = std::filesystem;
  const std::string file = fs::is_directory(path) ? (fs::path(path) / "session.json").string() : path;
  if (!fs::exists(file)) throw Error(file + ": no such session file (expected a directory holding session.json)");
  return SessionFromJsonText(ReadFile(file), file);
}

Session SessionFromJsonText(const std::string& text, const std::string& file) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, or out_of_range.406 for 1e999
    throw Error(fmt::format("{}: not valid JSON: {}", file, e.what()));
  }
  Session s;
  try {
    if (!j.contains("site")) throw Error(file + ": missing \"site\"");
    const auto& site = j["site"];
    const std::string w = file + ": site";
    const double g = Num(site, "gravity_mps2", w);
    s.site = Site::At(Num(site, "latitude_deg", w), Num(site, "height_m", w), g);
    s.site.gravity_measured = site.value("gravity_measured", false);
    if (site.contains("earth_rate_radps")) s.site.earth_rate_radps = Num(site, "earth_rate_radps", w);
    s.sample_rate_hz = Num(j, "sample_rate_hz", file);
    if (!(s.sample_rate_hz > 0)) throw Error(fmt::format("{}: sample_rate_hz = {} (Hz); expected > 0", file, s.sample_rate_hz));
    s.imu_name = j.value("imu", "");
    s.procedure = j.value("procedure", "");
    if (j.contains("nominal")) s.nominal = ImuModelFromJsonText(j["nominal"].dump(), file + ": nominal");
    s.nominal.name = s.imu_name;
    int i = 0;
    for (const auto& p : j.value("positions", nlohmann::json::array())) {
      const std::string where = fmt::format("{}: positions[{}]", file, i++);
      SessionPosition sp;
      sp.label = p.value("label", fmt::format("p{:02d}", i));
      if (!p.contains("orientation")) throw Error(where + ": missing \"orientation\"");
      sp.c_b_n = ParseAttitude(p["orientation"], where + ".orientation", &sp.orientation);
      sp.start_s = Num(p, "start_s", where);
      sp.end_s = Num(p, "end_s", where);
      if (!(sp.end_s > sp.start_s))
        throw Error(fmt::format("{}: end_s {} s is not after start_s {} s", where, sp.end_s, sp.start_s));
      s.positions.push_back(sp);
    }
    i = 0;
    for (const auto& r : j.value("rotations", nlohmann::json::array())) {
      const std::string where = fmt::format("{}: rotations[{}]", file, i++);
      SessionRotation sr;
      sr.label = r.value("label", fmt::format("r{:02d}", i));
      sr.frame = r.value("frame", "nav");
      if (!r.contains("axis") || !r["axis"].is_array() || r["axis"].size() != 3)
        throw Error(where + ": \"axis\" must be [x, y, z]");
      sr.axis = Eigen::Vector3d(r["axis"][0].get<double>(), r["axis"][1].get<double>(), r["axis"][2].get<double>());
      if (!(sr.axis.norm() > 0)) throw Error(where + ": \"axis\" is zero");
      sr.axis.normalize();
      sr.rate_radps = Num(r, "rate_radps", where);
      sr.turns = Num(r, "turns", where);
      if (r.contains("start_orientation"))
        sr.c_b_n_start = ParseAttitude(r["start_orientation"], where + ".start_orientation", &sr.orientation);
      sr.start_s = Num(r, "start_s", where);
      sr.end_s = Num(r, "end_s", where);
      if (!(sr.end_s > sr.start_s))
        throw Error(fmt::format("{}: end_s {} s is not after start_s {} s", where, sr.end_s, sr.start_s));
      s.rotations.push_back(sr);
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: {}", file, e.what()));
  }
  return s;
}

}  // namespace strapcal
