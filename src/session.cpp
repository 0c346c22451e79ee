#include "strapcal/session.hpp"

#include <cmath>
#include <filesystem>
#include <algorithm>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/printable.hpp"
#include "json_text.hpp"

namespace strapcal {
namespace {

using nlohmann::ordered_json;

ordered_json J(const Eigen::Vector3d& v) { return {v(0), v(1), v(2)}; }

ordered_json Attitude(const std::string& letters, const Eigen::Matrix3d& c) {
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

// A label is a short printable name: it is echoed in reports, tables and messages.
std::string Label(const std::string& l, const std::string& where) {
  if (l.size() > 200)
    throw Error(fmt::format("{}: label is {} bytes long; expected a short name (at most 200 bytes)", where, l.size()));
  for (unsigned char c : l)
    if (c < 0x20 || c == 0x7f)
      throw Error(fmt::format("{}: label \"{}\" holds a control character; expected a printable name", where,
                              Printable(l, 80)));
  return l;
}

double Num(const nlohmann::json& j, const char* key, const std::string& where) {
  if (!j.contains(key)) throw Error(fmt::format("{}: missing \"{}\"", where, key));
  if (!j[key].is_number()) throw Error(fmt::format("{}.{}: expected a number, got {}", where, key, j[key].dump()));
  return j[key].get<double>();
}

std::size_t Index(const nlohmann::json& j, const char* key, const std::string& where) {
  const auto& v = j[key];
  if (!v.is_number_integer() || v.get<long long>() < 0)
    throw Error(fmt::format("{}.{}: expected a sample index (an integer >= 0), got {}", where, key, v.dump()));
  return static_cast<std::size_t>(v.get<long long>());
}

std::string Str(const nlohmann::json& j, const char* key, const std::string& where, const std::string& fallback) {
  if (!j.contains(key)) return fallback;
  if (!j[key].is_string()) throw Error(fmt::format("{}.{}: expected a string, got {}", where, key, j[key].dump()));
  return j[key].get<std::string>();
}

// A window in seconds or in samples, exactly one of the two.
void ParseWindow(const nlohmann::json& j, const std::string& where, SessionWindow* w) {
  const bool in_s = j.contains("start_s") || j.contains("end_s");
  const bool in_samples = j.contains("start_sample") || j.contains("end_sample");
  if (in_s && in_samples)
    throw Error(where + ": give the window in seconds (start_s, end_s) or in samples (start_sample, end_sample), "
                        "not both");
  if (in_samples) {
    for (const char* k : {"start_sample", "end_sample"})
      if (!j.contains(k)) throw Error(fmt::format("{}: missing \"{}\"", where, k));
    w->start_sample = Index(j, "start_sample", where);
    w->end_sample = Index(j, "end_sample", where);
    if (!(*w->end_sample > *w->start_sample))
      throw Error(fmt::format("{}: end_sample {} is not after start_sample {}", where, *w->end_sample,
                              *w->start_sample));
    return;
  }
  if (!in_s)
    throw Error(where + ": missing the window: \"start_s\" and \"end_s\" (s), or \"start_sample\" and \"end_sample\" "
                        "(sample indices)");
  w->start_s = Num(j, "start_s", where);
  w->end_s = Num(j, "end_s", where);
  if (!(w->end_s > w->start_s))
    throw Error(fmt::format("{}: end_s {} s is not after start_s {} s", where, w->end_s, w->start_s));
}

void PutWindow(const SessionWindow& w, ordered_json* j) {
  if (w.start_sample && w.end_sample) {
    (*j)["start_sample"] = *w.start_sample;
    (*j)["end_sample"] = *w.end_sample;
  } else {
    (*j)["start_s"] = w.start_s;
    (*j)["end_s"] = w.end_s;
  }
}

template <typename F>
auto Unit(const nlohmann::json& u, const char* key, const std::string& where, F parse, decltype(parse("")) fallback) {
  if (!u.contains(key)) return fallback;
  if (!u[key].is_string()) throw Error(fmt::format("{}.{}: expected a unit word, got {}", where, key, u[key].dump()));
  try {
    return parse(u[key].get<std::string>());
  } catch (const Error& e) {
    throw Error(fmt::format("{}.{}: {}", where, key, e.what()));
  }
}

}  // namespace

std::string ToJson(const Session& s) {
  ordered_json j;
  j["format"] = "strapcal-session";
  j["version"] = 1;
  j["imu"] = s.imu_name;
  j["procedure"] = s.procedure;
  if (s.site)
    j["site"] = {{"latitude_deg", s.site->latitude_deg},
                 {"height_m", s.site->height_m},
                 {"gravity_mps2", s.site->gravity_mps2},
                 {"gravity_measured", s.site->gravity_measured},
                 {"earth_rate_radps", s.site->earth_rate_radps}};
  if (s.sample_rate_hz > 0) j["sample_rate_hz"] = s.sample_rate_hz;
  if (s.recording.size() == 1) j["recording"] = s.recording[0];
  else j["recording"] = s.recording;
  j["units"] = {{"time", ToString(s.time_unit)}, {"gyro", ToString(s.gyro_unit)}, {"accel", ToString(s.accel_unit)}};
  if (s.nominal)
    j["nominal"] = {{"gyro", ordered_json::parse(TriadToJson(s.nominal->gyro))},
                    {"accel", ordered_json::parse(TriadToJson(s.nominal->accel))}};
  ordered_json pos = ordered_json::array();
  for (const auto& p : s.positions) {
    ordered_json x;
    x["label"] = p.label;
    if (p.c_b_n) x["orientation"] = Attitude(p.orientation, *p.c_b_n);
    PutWindow(p, &x);
    if (p.accel_mean) x["accel_mean"] = J(*p.accel_mean);
    if (p.specific_force_mps2) x["specific_force_mps2"] = J(*p.specific_force_mps2);
    if (!p.up_axis.empty()) x["up_axis"] = p.up_axis;
    if (!p.suggested_orientation.empty()) x["suggested_orientation"] = p.suggested_orientation;
    pos.push_back(x);
  }
  j["positions"] = pos;
  ordered_json rot = ordered_json::array();
  for (const auto& r : s.rotations) {
    ordered_json x;
    x["label"] = r.label;
    x["frame"] = r.frame;
    x["axis"] = J(r.axis);
    if (r.rate_radps != 0) x["rate_radps"] = r.rate_radps;
    if (r.turns != 0) x["turns"] = r.turns;
    if (r.angle_rad) x["angle_deg"] = units::RadToDeg(*r.angle_rad);
    if (r.c_b_n_start) x["start_orientation"] = Attitude(r.orientation, *r.c_b_n_start);
    PutWindow(r, &x);
    rot.push_back(x);
  }
  j["rotations"] = rot;
  if (!s.notes.empty()) j["notes"] = s.notes;
  return j.dump(2) + "\n";
}

void SaveSession(const Session& s, const std::string& file) { WriteFileAtomic(file, ToJson(s)); }

Session LoadSession(const std::string& path) {
  namespace fs = std::filesystem;
  const std::string file = fs::is_directory(path) ? (fs::path(path) / "session.json").string() : path;
  if (!fs::exists(file)) throw Error(file + ": no such session file (expected a directory holding session.json)");
  return SessionFromJsonText(ReadFile(file), file);
}

std::vector<std::string> SessionRecordingFiles(const std::string& path, const Session& s) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::is_directory(path) ? fs::path(path) : fs::path(path).parent_path();
  const std::string session_file = fs::is_directory(path) ? (fs::path(path) / "session.json").string() : path;
  std::vector<std::string> out;
  for (const std::string& f : s.recording) {
    if (fs::path(f).is_absolute())
      throw Error(fmt::format("{}: recording \"{}\" is an absolute path; give it relative to the session's folder, so "
                              "that the folder can be moved", session_file, Printable(f, 200)));
    const std::string p = (dir.empty() ? fs::path(f) : dir / f).string();
    if (SameFile(p, session_file))
      throw Error(fmt::format("{}: recording \"{}\" is the session file itself; name the recording's file (e.g. "
                              "imu.csv)", session_file, Printable(f, 200)));
    if (IsDirectory(p))
      throw Error(fmt::format("{}: recording \"{}\" is a directory ({}); name the recording's file in it",
                              session_file, Printable(f, 200), p));
    out.push_back(p);
  }
  return out;
}

void CheckSessionNamesRecording(const std::string& session_file, const Session& s,
                                const std::vector<std::string>& files) {
  if (!s.recording_given) return;
  const std::vector<std::string> named = SessionRecordingFiles(session_file, s);
  bool same = named.size() == files.size();
  for (std::size_t i = 0; same && i < files.size(); ++i) same = SameFile(named[i], files[i]);
  if (!same)
    throw Error(fmt::format("{}: the session names its recording \"{}\" ({}), but {} {} given; give that file, or "
                            "correct \"recording\" in the session",
                            session_file, Printable(fmt::format("{}", fmt::join(s.recording, "\", \"")), 200),
                            PathExists(named[0]) ? "found" : "not found", Printable(fmt::format("{}", fmt::join(files, " + ")), 200),
                            files.size() == 1 ? "is" : "are"));
}

Session SessionFromJsonText(const std::string& text, const std::string& file) {
  const nlohmann::json j = json_text::Parse(text, file);
  if (!j.is_object()) throw Error(file + ": expected a JSON object (a strapcal session, docs/session.md)");
  Session s;
  s.source = file;
  try {
    if (j.contains("version") && !(j["version"].is_number_integer() && j["version"].get<long long>() == 1))
      throw Error(fmt::format("{}: \"version\" is {}; this strapcal reads version 1", file,
                              Printable(j["version"].dump(), 40)));
    if (j.contains("format") && j["format"] != "strapcal-session")
      throw Error(fmt::format("{}: \"format\" is {}; expected \"strapcal-session\"", file, j["format"].dump()));
    if (j.contains("site")) {
      const auto& site = j["site"];
      const std::string w = file + ": site";
      if (!site.is_object()) throw Error(w + ": expected an object {\"latitude_deg\": ..., \"height_m\": ...}");
      std::optional<double> g;
      if (site.contains("gravity_mps2")) g = Num(site, "gravity_mps2", w);
      try {
        s.site = Site::At(Num(site, "latitude_deg", w), Num(site, "height_m", w), g);
      } catch (const Error& e) {
        if (std::string(e.what()).rfind(w, 0) == 0) throw;
        throw Error(w + ": " + e.what());
      }
      s.site->gravity_measured = site.value("gravity_measured", g.has_value());
      if (site.contains("earth_rate_radps")) s.site->earth_rate_radps = Num(site, "earth_rate_radps", w);
    }
    if (j.contains("sample_rate_hz")) {
      s.sample_rate_hz = Num(j, "sample_rate_hz", file);
      if (!(s.sample_rate_hz > 0))
        throw Error(fmt::format("{}: sample_rate_hz = {} (Hz); expected > 0", file, s.sample_rate_hz));
    }
    s.imu_name = Str(j, "imu", file, "");
    s.procedure = Str(j, "procedure", file, "");
    if (j.contains("recording")) {
      const auto& r = j["recording"];
      s.recording.clear();
      if (r.is_string()) s.recording.push_back(r.get<std::string>());
      else if (r.is_array() && (r.size() == 1 || r.size() == 2))
        for (const auto& f : r) {
          if (!f.is_string()) throw Error(file + ": recording: expected file names, got " + f.dump());
          s.recording.push_back(f.get<std::string>());
        }
      else
        throw Error(file + ": recording: expected a file name, or [accelerometer file, gyro file]");
      for (const std::string& f : s.recording)
        if (f.empty()) throw Error(file + ": recording: empty file name");
      s.recording_given = true;
    }
    if (j.contains("units")) {
      const auto& u = j["units"];
      const std::string w = file + ": units";
      if (!u.is_object()) throw Error(w + ": expected {\"time\": \"s\", \"gyro\": \"counts\", \"accel\": \"counts\"}");
      s.time_unit = Unit(u, "time", w, ParseTimeUnit, TimeUnit::kS);
      s.gyro_unit = Unit(u, "gyro", w, ParseValueUnit, ValueUnit::kCounts);
      s.accel_unit = Unit(u, "accel", w, ParseValueUnit, ValueUnit::kCounts);
      if (!IsGyroUnit(s.gyro_unit))
        throw Error(fmt::format("{}.gyro: \"{}\" is not a gyro unit; expected {}", w, ToString(s.gyro_unit), UnitWords(true)));
      if (!IsAccelUnit(s.accel_unit))
        throw Error(fmt::format("{}.accel: \"{}\" is not an accelerometer unit; expected {}", w,
                                ToString(s.accel_unit), UnitWords(false)));
    }
    if (j.contains("nominal")) {
      s.nominal = ImuModelFromJsonText(j["nominal"].dump(), file + ": nominal");
      s.nominal->name = s.imu_name;
    }
    if (j.contains("positions") && !j["positions"].is_array()) throw Error(file + ": positions: expected a list");
    int i = 0;
    for (const auto& p : j.value("positions", nlohmann::json::array())) {
      const std::string where = fmt::format("{}: positions[{}]", file, i++);
      if (!p.is_object()) throw Error(where + ": expected an object");
      SessionPosition sp;
      sp.label = Label(Str(p, "label", where, fmt::format("p{:02d}", i)), where);
      if (p.contains("orientation")) sp.c_b_n = ParseAttitude(p["orientation"], where + ".orientation", &sp.orientation);
      ParseWindow(p, where, &sp);
      if (p.contains("accel_mean")) sp.accel_mean = json_text::Vector3(p["accel_mean"], where + ".accel_mean");
      if (p.contains("specific_force_mps2"))
        sp.specific_force_mps2 = json_text::Vector3(p["specific_force_mps2"], where + ".specific_force_mps2");
      sp.up_axis = Str(p, "up_axis", where, "");
      sp.suggested_orientation = Str(p, "suggested_orientation", where, "");
      s.positions.push_back(sp);
    }
    if (j.contains("rotations") && !j["rotations"].is_array()) throw Error(file + ": rotations: expected a list");
    i = 0;
    for (const auto& r : j.value("rotations", nlohmann::json::array())) {
      const std::string where = fmt::format("{}: rotations[{}]", file, i++);
      if (!r.is_object()) throw Error(where + ": expected an object");
      SessionRotation sr;
      sr.label = Label(Str(r, "label", where, fmt::format("r{:02d}", i)), where);
      sr.frame = Str(r, "frame", where, "nav");
      if (sr.frame != "nav" && sr.frame != "body")
        throw Error(fmt::format("{}.frame: \"{}\"; expected \"nav\" (axis in ENU) or \"body\"", where, sr.frame));
      if (!r.contains("axis")) throw Error(where + ": missing \"axis\" [x, y, z]");
      sr.axis = json_text::Vector3(r["axis"], where + ".axis");
      if (!(sr.axis.norm() > 0) || !sr.axis.allFinite()) throw Error(where + ": \"axis\" is zero");
      sr.axis.normalize();
      if (r.contains("rate_radps")) sr.rate_radps = Num(r, "rate_radps", where);
      if (r.contains("turns")) sr.turns = Num(r, "turns", where);
      if (r.contains("angle_deg")) sr.angle_rad = units::DegToRad(Num(r, "angle_deg", where));
      if (sr.rate_radps == 0 && !sr.angle_rad)
        throw Error(where + ": a rotation needs its rate (\"rate_radps\", rad/s) or its angle (\"angle_deg\", deg)");
      if (r.contains("start_orientation"))
        sr.c_b_n_start = ParseAttitude(r["start_orientation"], where + ".start_orientation", &sr.orientation);
      ParseWindow(r, where, &sr);
      s.rotations.push_back(sr);
    }
    if (j.contains("notes")) {
      if (!j["notes"].is_array()) throw Error(file + ": notes: expected a list of strings");
      for (const auto& n : j["notes"]) {
        if (!n.is_string()) throw Error(file + ": notes: expected a list of strings, got " + n.dump());
        s.notes.push_back(n.get<std::string>());
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: {}", file, e.what()));
  }
  return s;
}

ReaderOptions SessionReaderOptions(const Session& s) {
  ReaderOptions o = ImuCsvReaderOptions();
  o.time_unit = s.time_unit;
  o.gyro_unit = s.gyro_unit;
  o.accel_unit = s.accel_unit;
  if (s.time_unit == TimeUnit::kSamples) o.rate_hz = s.sample_rate_hz;
  return o;
}

std::pair<double, double> WindowTimes(const Recording& rec, const SessionWindow& w, const std::string& label) {
  if (!w.start_sample || !w.end_sample) return {w.start_s, w.end_s};
  const std::size_t n = rec.size();
  if (*w.start_sample >= n || *w.end_sample > n)
    throw Error(fmt::format("\"{}\": window of samples {} to {} ends beyond the recording's {} samples", label,
                            *w.start_sample, *w.end_sample, n));
  const double dt = n > 1 ? rec.t[n - 1] - rec.t[n - 2] : 1.0;
  return {rec.t[*w.start_sample], *w.end_sample < n ? rec.t[*w.end_sample] : rec.t[n - 1] + dt};
}

void CheckSessionWindows(const Session& s, const Recording& rec) {
  const std::string file = s.source.empty() ? "session" : s.source;
  const std::size_t n = rec.size();
  if (n < 2) return;
  const double dt = (rec.t[n - 1] - rec.t[0]) / static_cast<double>(n - 1);
  const double t0 = rec.t[0], t1 = rec.t[n - 1] + dt;
  auto check = [&](const SessionWindow& w, const std::string& label, const char* kind) {
    if (!(w.end_s > w.start_s))
      throw Error(fmt::format("{}: {} \"{}\" ends ({} s) before it starts ({} s)", file, kind, label, w.end_s, w.start_s));
    if (w.start_s < t0 - dt || w.end_s > t1 + dt)
      throw Error(fmt::format("{}: {} \"{}\" ({} s to {} s) reaches outside the recording ({} s to {} s); a window is "
                              "never cut silently: fix the session or give the whole recording",
                              file, kind, label, w.start_s, w.end_s, t0, t1));
  };
  for (const auto& p : s.positions) check(p, p.label, "position");
  for (const auto& r : s.rotations) check(r, r.label, "rotation");
  for (std::size_t i = 0; i < s.rotations.size(); ++i)
    for (std::size_t k = 0; k < i; ++k) {
      const SessionRotation &a = s.rotations[k], &b = s.rotations[i];
      if (b.start_s < a.end_s && a.start_s < b.end_s)
        throw Error(fmt::format("{}: rotations \"{}\" ({} s to {} s) and \"{}\" ({} s to {} s) {}; each rotation "
                                "needs samples of its own",
                                file, a.label, a.start_s, a.end_s, b.label, b.start_s, b.end_s,
                                a.start_s == b.start_s && a.end_s == b.end_s ? "are the same window" : "overlap"));
    }
  std::vector<const SessionPosition*> order;
  for (const auto& p : s.positions) order.push_back(&p);
  std::sort(order.begin(), order.end(), [](auto* a, auto* b) { return a->start_s < b->start_s; });
  for (std::size_t i = 1; i < order.size(); ++i) {
    const SessionPosition& a = *order[i - 1];
    const SessionPosition& b = *order[i];
    if (b.start_s == a.start_s && b.end_s == a.end_s)
      throw Error(fmt::format("{}: positions \"{}\" and \"{}\" are the same window ({} s to {} s); its samples would "
                              "count twice and shrink the sigmas as if they were new data",
                              file, a.label, b.label, a.start_s, a.end_s));
    if (b.start_s < a.end_s)
      throw Error(fmt::format("{}: positions \"{}\" ({} s to {} s) and \"{}\" ({} s to {} s) overlap by {:.6g} s; each "
                              "position needs samples of its own",
                              file, a.label, a.start_s, a.end_s, b.label, b.start_s, b.end_s,
                              std::min(a.end_s, b.end_s) - b.start_s));
  }
  if (s.sample_rate_hz > 0 && s.time_unit != TimeUnit::kSamples && std::abs(1 / dt - s.sample_rate_hz) > 0.01 * s.sample_rate_hz)
    throw Error(fmt::format("{}: sample_rate_hz = {} (Hz), but the recording's times give {:.6g} Hz; fix or remove "
                            "sample_rate_hz",
                            file, s.sample_rate_hz, 1 / dt));
}

void CheckWindowsStatic(const Session& s, const Recording& rec, double trim_s) {
  const std::size_t n = s.positions.size();
  if (n < 3) return;
  std::vector<double> stat[2];  // accel, gyro
  for (const auto& p : s.positions) {
    const auto [a, b] = WindowTimes(rec, p);
    const std::size_t i0 = rec.LowerIndex(a + trim_s), i1 = rec.LowerIndex(b - trim_s);
    for (int k = 0; k < 2; ++k) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero(), sum2 = Eigen::Vector3d::Zero();
      const Eigen::Vector3d x0 = i1 > i0 ? (k == 0 ? rec.accel[i0] : rec.gyro[i0]) : Eigen::Vector3d::Zero();
      for (std::size_t i = i0; i < i1; ++i) {
        const Eigen::Vector3d d = (k == 0 ? rec.accel[i] : rec.gyro[i]) - x0;  // shifted: no cancellation
        sum += d;
        sum2 += d.cwiseAbs2();
      }
      const double m = static_cast<double>(i1 > i0 + 1 ? i1 - i0 : 2);
      stat[k].push_back(((sum2 - sum.cwiseAbs2() / m) / (m - 1)).cwiseMax(0.0).norm());
    }
  }
  for (int k = 0; k < 2; ++k) {
    std::vector<double> sorted = stat[k];
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(n / 2), sorted.end());
    const double median = sorted[n / 2];
    if (!(median > 0)) continue;
    for (std::size_t i = 0; i < n; ++i)
      if (stat[k][i] > kNotStaticRatio * median) {
        const auto [a, b] = WindowTimes(rec, s.positions[i]);
        throw Error(fmt::format(
            "{}: position \"{}\" ({:g} s to {:g} s, less --trim {:g} s at each end) is not static: the variance of its "
            "{} outputs is {:.3g} times the median of the session's positions (more than {:g}: motion, such as a slew, "
            "inside the window); move the window's start or end, or raise --trim",
            s.source.empty() ? rec.source : s.source, Printable(s.positions[i].label, 80), a, b, trim_s,
            k == 0 ? "accelerometer" : "gyro", stat[k][i] / median, kNotStaticRatio));
      }
  }
}

void ResolveWindows(Session* s, const Recording& rec) {
  for (auto& p : s->positions) std::tie(p.start_s, p.end_s) = WindowTimes(rec, p);
  for (auto& r : s->rotations) std::tie(r.start_s, r.end_s) = WindowTimes(rec, r);
}

}  // namespace strapcal
