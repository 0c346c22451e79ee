#include "strapcal/batch.hpp"
#include "strapcal/thermal.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <limits>
#include <mutex>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/units.hpp"
#include "json_text.hpp"
#include "parallel.hpp"

namespace strapcal {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const std::vector<std::string> kUnitKeys = {"serial", "input", "session", "simulate", "previous", "prior",
                                            "reader", "calibrate", "limits", "thermal"};
const std::vector<std::string> kLimitKeys = {
    "max_gyro_scale_factor_change_ppm", "max_accel_scale_factor_change_ppm", "max_gyro_bias_degph",
    "max_accel_bias_ug", "max_gyro_bias_change_degph", "max_accel_bias_change_ug", "min_chi2_p_value"};

// The metric groups: a name and its three axes (or one value).
const char* const kAxisGroups[] = {"gyro_sf_change_ppm",   "accel_sf_change_ppm",   "gyro_bias_degph",
                                   "accel_bias_ug",        "gyro_bias_change_degph", "accel_bias_change_ug"};
const char* const kTruthGroups[] = {"gyro_sf_error_ppm",  "gyro_sf_error_sigma",  "gyro_bias_error_degph",
                                    "gyro_bias_error_sigma", "accel_sf_error_ppm", "accel_sf_error_sigma",
                                    "accel_bias_error_ug",  "accel_bias_error_sigma"};

std::vector<std::string> MakeMetricNames() {
  std::vector<std::string> n;
  for (const char* g : kAxisGroups)
    for (const char* a : {"_x", "_y", "_z"}) n.push_back(std::string(g) + a);
  n.push_back("gyro_chi2_p");
  n.push_back("accel_chi2_p");
  for (const char* g : kTruthGroups)
    for (const char* a : {"_x", "_y", "_z"}) n.push_back(std::string(g) + a);
  return n;
}

std::size_t MetricIndex(const std::string& name) {
  const auto& n = BatchMetricNames();
  const auto it = std::find(n.begin(), n.end(), name);
  if (it == n.end()) throw std::logic_error("unknown batch metric " + name);
  return static_cast<std::size_t>(it - n.begin());
}

void SetAxes(std::vector<double>* m, const std::string& group, const Eigen::Vector3d& v) {
  const std::size_t i = MetricIndex(group + "_x");
  for (int a = 0; a < 3; ++a) (*m)[i + static_cast<std::size_t>(a)] = v(a);
}

std::string Join(const std::vector<std::string>& v, const char* sep) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? sep : "") + v[i];
  return s;
}

std::uint64_t Fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return h;
}

bool SafeSerial(const std::string& s) {
  if (s.empty() || s.size() > 100 || s[0] == '.') return false;
  return std::all_of(s.begin(), s.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '.' || c == '_' ||
           c == '-';
  });
}

std::string InDir(const std::string& base_dir, const std::string& file) {
  if (base_dir.empty() || file.empty() || fs::path(file).is_absolute()) return file;
  return (fs::path(base_dir) / file).lexically_normal().string();
}

// Object-valued keys merge key by key over the defaults; others replace them.
json Merge(const json& defaults, const json& unit) {
  json out = defaults;
  for (auto it = unit.begin(); it != unit.end(); ++it) {
    if (it->is_object() && out.contains(it.key()) && out[it.key()].is_object())
      for (auto k = it->begin(); k != it->end(); ++k) out[it.key()][k.key()] = *k;
    else
      out[it.key()] = *it;
  }
  return out;
}

void CheckKeys(const json& j, const std::vector<std::string>& keys, const std::string& where, const char* what) {
  if (!j.is_object()) throw UsageError(fmt::format("{}: expected a JSON object ({}), got {}", where, what, Printable(j.dump(), 60)));
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find(keys.begin(), keys.end(), it.key()) == keys.end())
      throw UsageError(fmt::format("{}: unknown key \"{}\" ({}); expected one of {}", where, Printable(it.key(), 40),
                                   what, Join(keys, ", ")));
}

BatchLimits LimitsOf(const json& j, const std::string& where) {
  CheckKeys(j, kLimitKeys, where, "limits");
  BatchLimits l;
  std::optional<double>* fields[] = {&l.max_gyro_scale_factor_change_ppm, &l.max_accel_scale_factor_change_ppm,
                                     &l.max_gyro_bias_degph,              &l.max_accel_bias_ug,
                                     &l.max_gyro_bias_change_degph,       &l.max_accel_bias_change_ug,
                                     &l.min_chi2_p_value};
  for (std::size_t i = 0; i < kLimitKeys.size(); ++i) {
    const auto it = j.find(kLimitKeys[i]);
    if (it == j.end() || it->is_null()) continue;
    if (!it->is_number() || !(it->get<double>() >= 0) || !std::isfinite(it->get<double>()))
      throw UsageError(fmt::format("{}.{}: expected a number >= 0, got {}", where, kLimitKeys[i], Printable(it->dump(), 40)));
    *fields[i] = it->get<double>();
  }
  return l;
}

BatchUnit UnitOf(const json& merged, const std::string& where, const std::string& base_dir) {
  CheckKeys(merged, kUnitKeys, where, "unit");
  BatchUnit u;
  const auto str = [&](const char* key) -> std::string {
    const auto it = merged.find(key);
    if (it == merged.end() || it->is_null()) return "";
    if (!it->is_string()) throw UsageError(fmt::format("{}.{}: expected a string, got {}", where, key, Printable(it->dump(), 60)));
    return it->get<std::string>();
  };
  u.serial = str("serial");
  if (!SafeSerial(u.serial))
    throw UsageError(fmt::format("{}.serial: \"{}\" is not a usable serial number; expected 1 to 100 of A-Z a-z 0-9 . _ - "
                                 "(not starting with '.'): it names the unit's files", where, Printable(u.serial, 40)));
  const std::string w = where + " (" + u.serial + ")";
  // "thermal": the unit's inputs are the sessions of a thermal calibration (thermal.hpp), any number of them.
  const bool thermal = merged.contains("thermal") && !merged["thermal"].is_null();
  if (const auto it = merged.find("input"); it != merged.end() && !it->is_null()) {
    if (it->is_string()) u.input = {InDir(base_dir, it->get<std::string>())};
    else if (it->is_array() && !it->empty() && it->size() <= (thermal ? 1000u : 2u) &&
             std::all_of(it->begin(), it->end(), [](const json& x) { return x.is_string(); }))
      for (const json& x : *it) u.input.push_back(InDir(base_dir, x.get<std::string>()));
    else
      throw UsageError(fmt::format("{}.input: expected a session directory, session.json or recording file, or a list "
                                   "of one or two recording files, got {}", w, Printable(it->dump(), 60)));
  }
  u.session = InDir(base_dir, str("session"));
  u.previous = InDir(base_dir, str("previous"));
  const bool sim = merged.contains("simulate") && !merged["simulate"].is_null();
  if (sim == !u.input.empty())
    throw UsageError(fmt::format("{}: give either \"input\" (a session or recording files) or \"simulate\" "
                                 "(simulation settings), not {}", w, sim ? "both" : "neither"));
  if (sim) {
    if (!u.session.empty()) throw UsageError(fmt::format("{}: \"session\" goes with recording files, not \"simulate\"", w));
    u.simulate = SimulationSpec{};
    ApplySimulationSettings(merged["simulate"].dump(), w + ".simulate", &*u.simulate, base_dir);
  }
  if (const auto it = merged.find("prior"); it != merged.end() && !it->is_null()) {
    if (it->is_string()) u.prior_file = InDir(base_dir, it->get<std::string>());
    else if (it->is_object()) u.prior_json = it->dump();
    else throw UsageError(fmt::format("{}.prior: expected a file name or an object like truth.json's, got {}", w,
                                      Printable(it->dump(), 60)));
  }
  if (merged.contains("reader")) {
    u.reader_settings = merged["reader"].is_null() ? "{}" : merged["reader"].dump();
    ReaderOptions probe;
    ApplyReaderSettings(u.reader_settings, w + ".reader", &probe);  // bad keys and words refuse the manifest
  }
  if (merged.contains("calibrate") && !merged["calibrate"].is_null())
    ApplyCalibrateSettings(merged["calibrate"].dump(), w + ".calibrate", &u.options, base_dir);
  if (merged.contains("limits") && !merged["limits"].is_null()) u.limits = LimitsOf(merged["limits"], w + ".limits");
  if (thermal) {
    if (sim)
      throw UsageError(fmt::format("{}: \"thermal\" calibrates recorded sessions (\"input\"), not \"simulate\": "
                                   "simulate the sessions with `strapcal simulate --temperature-profile` first", w));
    u.thermal = ThermalOptions{};
    ApplyThermalSettings(merged["thermal"].dump(), w + ".thermal", &*u.thermal);
  }
  json fp = merged;
  fp.erase("limits");
  fp["base_dir"] = base_dir;
  u.fingerprint = fmt::format("{:016x}", Fnv1a(fp.dump()));
  return u;
}

double MaxAbs(const std::vector<double>& m, const std::string& group, bool* any) {
  const std::size_t i = MetricIndex(group + "_x");
  double worst = -1;
  *any = false;
  for (std::size_t a = 0; a < 3; ++a)
    if (std::isfinite(m[i + a])) {
      *any = true;
      worst = std::max(worst, std::abs(m[i + a]));
    }
  return worst;
}

// The figures of a converged result, against its previous calibration and its truth.
void FillMetrics(const CalibrationResult& r, const std::optional<CalibrationResult>& prev,
                 const std::optional<ImuModel>& truth, std::vector<double>* m) {
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const std::optional<TriadCalibration>& c = s == Sensor::kGyro ? r.gyro : r.accel;
    if (!c || !c->converged()) continue;
    const bool g = s == Sensor::kGyro;
    const char* p = g ? "gyro" : "accel";
    const auto eng = [g](const Eigen::Vector3d& v) {  // rad/s -> deg/h, m/s^2 -> ug
      return Eigen::Vector3d(g ? v / units::kDegPerHour : v / units::kMicroG);
    };
    const Eigen::Vector3d input_bias = c->bias.cwiseQuotient(c->scale_factor);
    SetAxes(m, fmt::format("{}_bias_{}", p, g ? "degph" : "ug"), eng(input_bias));
    (*m)[MetricIndex(fmt::format("{}_chi2_p", p))] = c->dof > 0 ? c->chi2_p_value : kNaN;
    if (prev) {
      const std::optional<TriadCalibration>& q = g ? prev->gyro : prev->accel;
      if (q) {
        SetAxes(m, fmt::format("{}_sf_change_ppm", p),
                (c->scale_factor.cwiseAbs().cwiseQuotient(q->scale_factor.cwiseAbs()).array() - 1.0).matrix() / units::kPpm);
        SetAxes(m, fmt::format("{}_bias_change_{}", p, g ? "degph" : "ug"),
                eng(input_bias - q->bias.cwiseQuotient(q->scale_factor)));
      }
    }
    if (truth) {
      // A model with non-orthogonality is compared in the triangular convention it can identify.
      const TriadModel t = c->model == "m9" || c->model == "m12q" ? TriangularEquivalent(truth->triad(s)) : truth->triad(s);
      const Eigen::Vector3d ka = c->scale_factor.cwiseAbs(), kt = t.scale_factor.cwiseAbs();
      SetAxes(m, fmt::format("{}_sf_error_ppm", p), (ka.cwiseQuotient(kt).array() - 1.0).matrix() / units::kPpm);
      SetAxes(m, fmt::format("{}_sf_error_sigma", p), (ka - kt).cwiseQuotient(c->scale_factor_sd));
      SetAxes(m, fmt::format("{}_bias_error_{}", p, g ? "degph" : "ug"),
              eng(input_bias - t.bias.cwiseQuotient(t.scale_factor)));
      SetAxes(m, fmt::format("{}_bias_error_sigma", p), (c->bias - t.bias).cwiseQuotient(c->bias_sd));
    }
  }
}

CalibrationFailure FailureOf(const BatchUnit& unit, const std::string& message, CalibrationStatus status,
                             const CalibrationResult* r) {
  CalibrationFailure f;
  f.message = message;
  f.status = status;
  f.method = ToString(unit.options.method);
  f.sensor = unit.options.sensor == SensorChoice::kAuto ? (unit.options.method == Method::kRate ? "gyro" : "both")
                                                        : ToString(unit.options.sensor);
  f.source = r && !r->source.empty() ? r->source : unit.simulate ? "simulated" : Join(unit.input, " + ");
  if (r) {
    f.positions = r->positions;
    f.site = r->site;
  }
  return f;
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string Number(double v) { return std::isfinite(v) ? fmt::format("{:.9g}", v) : ""; }
json JsonNumber(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json RowJson(const BatchUnitResult& u) {
  json m = json::object();
  const auto& names = BatchMetricNames();
  for (std::size_t i = 0; i < names.size(); ++i) m[names[i]] = JsonNumber(u.metrics[i]);
  return {{"serial", u.serial},     {"verdict", ToString(u.verdict)}, {"status", ToString(u.status)},
          {"message", u.message},   {"failed_checks", u.failed_checks}, {"notes", u.notes},
          {"method", u.method},     {"source", u.source},           {"result", u.result_file},
          {"seconds", u.seconds},   {"skipped", u.skipped},         {"metrics", m}};
}

// The row file of a unit done: its figures (limits are judged when read back).
std::string RowFileJson(const BatchUnitResult& u, const std::string& fingerprint) {
  json j = RowJson(u);
  j.erase("failed_checks");
  j.erase("notes");
  j.erase("skipped");
  j["format"] = "strapcal-batch-unit";
  j["version"] = 1;
  j["fingerprint"] = fingerprint;
  return j.dump(1) + "\n";
}

// A row read back; false when it is not one (then the unit is done again).
bool ReadRow(const std::string& file, const std::string& fingerprint, BatchUnitResult* u) {
  try {
    const json j = json::parse(ReadFile(file));
    if (j.value("format", "") != "strapcal-batch-unit" || j.value("fingerprint", "") != fingerprint) return false;
    u->serial = j.at("serial").get<std::string>();
    const std::string v = j.at("verdict").get<std::string>();
    u->verdict = v == "error" ? UnitVerdict::kError : v == "pass" ? UnitVerdict::kPass : UnitVerdict::kFail;
    u->status = ParseCalibrationStatus(j.at("status").get<std::string>());
    u->message = j.value("message", "");
    u->method = j.value("method", "");
    u->source = j.value("source", "");
    u->result_file = j.value("result", "");
    u->seconds = j.value("seconds", 0.0);
    u->metrics.assign(BatchMetricNames().size(), kNaN);
    const json& m = j.at("metrics");
    const auto& names = BatchMetricNames();
    for (std::size_t i = 0; i < names.size(); ++i)
      if (m.contains(names[i]) && m[names[i]].is_number()) u->metrics[i] = m[names[i]].get<double>();
    return true;
  } catch (const std::exception&) {
    return false;
  }
}

}  // namespace

const char* ToString(UnitVerdict v) {
  switch (v) {
    case UnitVerdict::kPass: return "pass";
    case UnitVerdict::kFail: return "fail";
    case UnitVerdict::kError: return "error";
  }
  return "?";
}

const std::vector<std::string>& BatchMetricNames() {
  static const std::vector<std::string> names = MakeMetricNames();
  return names;
}

double BatchUnitResult::Metric(const std::string& name) const {
  const auto& n = BatchMetricNames();
  const auto it = std::find(n.begin(), n.end(), name);
  const std::size_t i = static_cast<std::size_t>(it - n.begin());
  return it == n.end() || i >= metrics.size() ? kNaN : metrics[i];
}

namespace {
Manifest ManifestFromJson(const std::string& text, const std::string& file, const std::string& base_dir);
}  // namespace

// A value of the wrong type read with a typed default (j.value("first_seed", 1)
// on a string) throws the JSON library's type_error: named as the manifest's
// error, not an internal one (found by fuzz_manifest).
Manifest ManifestFromJsonText(const std::string& text, const std::string& file, const std::string& base_dir) {
  try {
    return ManifestFromJson(text, file, base_dir);
  } catch (const json::type_error& e) {
    std::string what = e.what();
    if (const auto k = what.find("] "); k != std::string::npos) what = what.substr(k + 2);
    throw UsageError(fmt::format("{}: a value of the wrong type: {}; docs/batch.md gives each key's type", file,
                                 Printable(what, 120)));
  }
}

namespace {
Manifest ManifestFromJson(const std::string& text, const std::string& file, const std::string& base_dir) {
  json j;
  try {
    j = json_text::Parse(text, file);
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
  CheckKeys(j, {"format", "version", "defaults", "limits", "units", "simulate_units"}, file, "manifest");
  if (!j.contains("format") || !j["format"].is_string() || j["format"].get<std::string>() != "strapcal-batch")
    throw UsageError(fmt::format("{}: \"format\" is {}; expected \"strapcal-batch\" (docs/batch.md)", file,
                                 j.contains("format") ? Printable(j["format"].dump(), 40) : "missing"));
  if (!j.contains("version") || j["version"] != 1)
    throw UsageError(fmt::format("{}: \"version\" is {}; expected 1", file,
                                 j.contains("version") ? Printable(j["version"].dump(), 20) : "missing"));
  json defaults = j.value("defaults", json::object());
  if (!defaults.is_object()) throw UsageError(file + ": \"defaults\": expected an object of unit keys");
  if (defaults.contains("serial") || defaults.contains("input"))
    throw UsageError(file + ": \"defaults\" cannot hold \"serial\" or \"input\": they belong to each unit");
  if (j.contains("limits")) {
    if (defaults.contains("limits")) throw UsageError(file + ": give the limits once: at the top or in \"defaults\"");
    defaults["limits"] = j["limits"];
  }
  Manifest m;
  m.source = file;
  const json units = j.value("units", json::array());
  if (!units.is_array()) throw UsageError(file + ": \"units\": expected a list of units");
  for (std::size_t i = 0; i < units.size(); ++i) {
    const std::string where = fmt::format("{}: units[{}]", file, i);
    if (!units[i].is_object()) throw UsageError(where + ": expected an object (a unit)");
    // A unit with its own input does not inherit the defaults' simulation (nor the reverse).
    json d = defaults;
    if (units[i].contains("input")) d.erase("simulate");
    if (units[i].contains("simulate")) d.erase("input");
    m.units.push_back(UnitOf(Merge(d, units[i]), where, base_dir));
  }
  if (j.contains("simulate_units")) {
    const json& g = j["simulate_units"];
    const std::string where = file + ": simulate_units";
    CheckKeys(g, {"count", "first_seed", "serial_prefix", "simulate"}, where, "simulated units");
    if (!g.contains("count") || !g["count"].is_number_unsigned() || g["count"].get<std::size_t>() == 0)
      throw UsageError(where + ".count: expected a whole number > 0");
    const std::size_t n = g["count"].get<std::size_t>();
    if (g.contains("first_seed") && !g["first_seed"].is_number_unsigned())
      throw UsageError(where + ".first_seed: expected a whole number >= 0");
    const std::uint64_t seed0 = g.value("first_seed", std::uint64_t{1});
    const std::string prefix = g.value("serial_prefix", std::string("SIM-"));
    const std::size_t digits = std::to_string(n).size();
    json sim = Merge(defaults.value("simulate", json::object()), g.value("simulate", json::object()));
    for (std::size_t i = 0; i < n; ++i) {
      json u = defaults;
      sim["seed"] = seed0 + i;
      u["simulate"] = sim;
      u["serial"] = fmt::format("{}{:0{}}", prefix, i + 1, digits);
      m.units.push_back(UnitOf(u, fmt::format("{}[{}]", where, i), base_dir));
    }
  }
  if (m.units.empty()) throw UsageError(file + ": no units: give \"units\" or \"simulate_units\"");
  std::vector<std::string> serials;
  for (const auto& u : m.units) serials.push_back(u.serial);
  std::sort(serials.begin(), serials.end());
  for (std::size_t i = 1; i < serials.size(); ++i)
    if (serials[i] == serials[i - 1])
      throw UsageError(fmt::format("{}: serial \"{}\" appears more than once; each unit needs its own", file, serials[i]));
  return m;
}

}  // namespace

Manifest LoadManifest(const std::string& file) {
  std::string text;
  try {
    text = ReadFile(file);
  } catch (const Error& e) {
    throw UsageError(e.what());
  }
  return ManifestFromJsonText(text, file, fs::absolute(file).parent_path().string());
}

void JudgeUnit(const BatchLimits& l, BatchUnitResult* u) {
  u->failed_checks.clear();
  u->notes.clear();
  if (u->verdict == UnitVerdict::kError) return;
  if (u->status != CalibrationStatus::kConverged) {
    u->verdict = UnitVerdict::kFail;
    return;
  }
  struct Check {
    const std::optional<double>& limit;
    const char* group;
    const char* unit;
    const char* absent;
  };
  const Check checks[] = {
      {l.max_gyro_scale_factor_change_ppm, "gyro_sf_change_ppm", "ppm", "no previous gyro calibration"},
      {l.max_accel_scale_factor_change_ppm, "accel_sf_change_ppm", "ppm", "no previous accelerometer calibration"},
      {l.max_gyro_bias_degph, "gyro_bias_degph", "deg/h", "no gyro calibration"},
      {l.max_accel_bias_ug, "accel_bias_ug", "ug", "no accelerometer calibration"},
      {l.max_gyro_bias_change_degph, "gyro_bias_change_degph", "deg/h", "no previous gyro calibration"},
      {l.max_accel_bias_change_ug, "accel_bias_change_ug", "ug", "no previous accelerometer calibration"}};
  const char* axes[] = {"x", "y", "z"};
  for (const Check& c : checks) {
    if (!c.limit) continue;
    bool any = false;
    MaxAbs(u->metrics, c.group, &any);
    if (!any) {
      u->notes.push_back(fmt::format("{} not checked: {}", c.group, c.absent));
      continue;
    }
    const std::size_t i = MetricIndex(std::string(c.group) + "_x");
    for (std::size_t a = 0; a < 3; ++a) {
      const double v = u->metrics[i + a];
      if (std::isfinite(v) && std::abs(v) > *c.limit)
        u->failed_checks.push_back(fmt::format("{}_{} = {:.4g} {} (limit {:g})", c.group, axes[a], v, c.unit, *c.limit));
    }
  }
  if (l.min_chi2_p_value)
    for (const char* name : {"gyro_chi2_p", "accel_chi2_p"}) {
      const double p = u->metrics[MetricIndex(name)];
      if (!std::isfinite(p)) {
        u->notes.push_back(fmt::format("{} not checked: no redundant positions (dof 0) or no such triad", name));
        continue;
      }
      if (p < *l.min_chi2_p_value)
        u->failed_checks.push_back(fmt::format("{} = {:.3g} (limit {:g}): the model does not fit", name, p,
                                               *l.min_chi2_p_value));
    }
  u->verdict = u->failed_checks.empty() ? UnitVerdict::kPass : UnitVerdict::kFail;
  u->message = u->failed_checks.empty() ? "" : "outside limits: " + Join(u->failed_checks, "; ");
}

BatchUnitResult CalibrateUnit(const BatchUnit& unit, bool keep_json) {
  const auto t0 = std::chrono::steady_clock::now();
  BatchUnitResult u;
  u.serial = unit.serial;
  u.method = ToString(unit.options.method);
  u.metrics.assign(BatchMetricNames().size(), kNaN);
  try {
    std::optional<CalibrationResult> prev;
    if (!unit.previous.empty()) prev = LoadCalibration(unit.previous);
    const Prior prior = !unit.prior_file.empty()   ? LoadPrior(unit.prior_file)
                        : !unit.prior_json.empty() ? PriorFromJsonText(unit.prior_json, unit.serial + ": prior")
                                                   : Prior{};
    std::optional<ImuModel> truth;
    CalibrationResult r;
    std::string thermal_json;  // a thermal unit's file: the calibration with its "thermal" object
    if (unit.simulate) {
      Recording rec;
      SimulationTruth tr;
      const Session s = SimulateRecording(*unit.simulate, &rec, &tr);
      r = Calibrate(s, rec, unit.options, prior);
      truth = tr.imu;  // what a calibration of this session can recover: the session's mean bias
      truth->gyro.bias = tr.gyro_session_bias;
      truth->accel.bias = tr.accel_session_bias;
    } else {
      ReaderOverride ro;
      if (unit.reader_settings != "{}")
        ro = [&unit](const ReaderOptions& base) {
          ReaderOptions o = base;
          ApplyReaderSettings(unit.reader_settings, "", &o);
          return o;
        };
      if (unit.thermal) {
        const ThermalResult th = CalibrateThermal(unit.input, unit.options, *unit.thermal, prior, ro);
        r = th.reference;
        r.status = th.status;
        r.message = th.message;
        if (th.converged() && keep_json) thermal_json = ToJson(th);
      } else {
        r = CalibrateInput(unit.input, unit.session, unit.options, prior, ro);
      }
    }
    u.status = r.status;
    u.source = r.source;
    if (r.status == CalibrationStatus::kConverged) {
      FillMetrics(r, prev, truth, &u.metrics);
      u.verdict = UnitVerdict::kPass;  // until judged
      if (keep_json) u.result_json = thermal_json.empty() ? ToJson(r) : thermal_json;
    } else {
      u.verdict = UnitVerdict::kFail;
      u.message = r.message;
      if (keep_json) u.result_json = ToJson(FailureOf(unit, r.message, r.status, &r));
    }
  } catch (const Error& e) {
    u.verdict = UnitVerdict::kError;
    u.status = CalibrationStatus::kFailed;
    u.message = e.what();
    if (keep_json) u.result_json = ToJson(FailureOf(unit, u.message, u.status, nullptr));
  } catch (const std::exception& e) {  // e.g. out of memory: this unit only
    u.verdict = UnitVerdict::kError;
    u.status = CalibrationStatus::kFailed;
    u.message = fmt::format("internal error: {}", e.what());
    if (keep_json) u.result_json = ToJson(FailureOf(unit, u.message, u.status, nullptr));
  }
  if (u.source.empty()) u.source = unit.simulate ? "simulated" : Join(unit.input, " + ");
  u.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  JudgeUnit(unit.limits, &u);
  return u;
}

std::string BatchOptions::Validate() const {
  if (jobs < 0) return fmt::format("invalid option: jobs = {} (threads); expected >= 0 (0 = every core)", jobs);
  return {};
}

BatchSummary RunBatch(const Manifest& manifest, const BatchOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string units_dir = o.out_dir.empty() ? "" : (fs::path(o.out_dir) / "units").string();
  if (!o.out_dir.empty()) {
    std::error_code ec;
    fs::create_directories(units_dir, ec);
    if (ec || !fs::is_directory(units_dir))
      throw Error(fmt::format("{}: cannot create the output directory: {}", units_dir, ec ? ec.message() : "not a directory"));
  }
  const auto file_of = [&](const std::string& serial, const char* suffix) {
    return (fs::path(units_dir) / (serial + suffix)).string();
  };
  BatchSummary sum;
  sum.manifest = manifest.source;
  const std::size_t n = manifest.units.size();
  sum.units.resize(n);
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < n; ++i) {
    const BatchUnit& unit = manifest.units[i];
    BatchUnitResult& u = sum.units[i];
    if (!o.out_dir.empty() && ReadRow(file_of(unit.serial, ".unit.json"), unit.fingerprint, &u) &&
        !(o.retry_failed && u.verdict != UnitVerdict::kPass)) {
      u.skipped = true;
      JudgeUnit(unit.limits, &u);
      if (o.keep_results && !u.result_file.empty()) {
        std::error_code ec;
        if (fs::exists(u.result_file, ec)) u.result_json = ReadFile(u.result_file);
      }
      ++sum.skipped;
      continue;
    }
    todo.push_back(i);
  }
  const unsigned jobs = ThreadCount(o.jobs, todo.size());
  sum.jobs = static_cast<int>(jobs);
  std::mutex mu;
  BatchProgress prog;
  prog.total = n;
  prog.done = prog.skipped = sum.skipped;
  for (const auto& u : sum.units)
    if (u.skipped && u.verdict != UnitVerdict::kPass) ++prog.failed;
  if (o.progress) {
    prog.elapsed_s = 0;
    o.progress(prog);
  }
  ParallelFor(todo.size(), jobs, [&](std::size_t k) {
    const BatchUnit& unit = manifest.units[todo[k]];
    BatchUnitResult u = CalibrateUnit(unit, true);
    if (!o.out_dir.empty()) {
      try {
        const bool ok = u.status == CalibrationStatus::kConverged;
        const std::string result = file_of(unit.serial, ".json"), failure = file_of(unit.serial, ".failure.json");
        WriteFileAtomic(ok ? result : failure, u.result_json);
        std::error_code ec;
        fs::remove(ok ? failure : result, ec);  // what an earlier run left of this unit
        u.result_file = ok ? result : failure;
        WriteFileAtomic(file_of(unit.serial, ".unit.json"), RowFileJson(u, unit.fingerprint));
      } catch (const std::exception& e) {
        u.verdict = UnitVerdict::kError;
        u.message = fmt::format("cannot write its result: {}", e.what());
      }
    }
    if (!o.keep_results) u.result_json.clear();
    std::lock_guard<std::mutex> lock(mu);
    ++prog.done;
    if (u.verdict != UnitVerdict::kPass) ++prog.failed;
    sum.units[todo[k]] = std::move(u);
    prog.elapsed_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (o.progress) o.progress(prog);
  });
  sum.calibrated = todo.size();
  for (const auto& u : sum.units) {
    if (u.verdict == UnitVerdict::kPass) ++sum.passed;
    else if (u.verdict == UnitVerdict::kFail) ++sum.failed;
    else ++sum.errors;
  }
  sum.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!o.out_dir.empty()) {
    WriteFileAtomic((fs::path(o.out_dir) / "summary.csv").string(), sum.ToCsv());
    WriteFileAtomic((fs::path(o.out_dir) / "summary.json").string(), sum.ToJson());
  }
  return sum;
}

std::string BatchSummary::ToCsv() const {
  std::string s = "serial,verdict,status";
  for (const auto& n : BatchMetricNames()) s += "," + n;
  s += ",failed_checks,seconds,skipped,method,source,result,message\n";
  for (const auto& u : units) {
    s += CsvField(u.serial) + "," + ToString(u.verdict) + "," + ToString(u.status);
    for (double v : u.metrics) s += "," + Number(v);
    s += "," + CsvField(Join(u.failed_checks, "; ")) + "," + fmt::format("{:.3f}", u.seconds) + "," +
         (u.skipped ? "1" : "0") + "," + CsvField(u.method) + "," + CsvField(u.source) + "," + CsvField(u.result_file) +
         "," + CsvField(u.message) + "\n";
  }
  return s;
}

std::string BatchSummary::ToJson() const {
  json j;
  j["format"] = "strapcal-batch-summary";
  j["version"] = 1;
  j["manifest"] = manifest;
  j["units_total"] = units.size();
  j["passed"] = passed;
  j["failed"] = failed;
  j["errors"] = errors;
  j["skipped_done"] = skipped;
  j["calibrated"] = calibrated;
  j["jobs"] = jobs;
  j["seconds"] = seconds;
  j["units_per_second"] = seconds > 0 && calibrated > 0 ? json(static_cast<double>(calibrated) / seconds) : json(nullptr);
  json us = json::array();
  for (const auto& u : units) us.push_back(RowJson(u));
  j["units"] = us;
  // Monte Carlo: the errors against truth of the simulated units that converged.
  json mc = json::object();
  const auto& names = BatchMetricNames();
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names[i].find("_error_") == std::string::npos) continue;
    double s1 = 0, s2 = 0;
    std::size_t k = 0;
    for (const auto& u : units)
      if (i < u.metrics.size() && std::isfinite(u.metrics[i])) {
        s1 += u.metrics[i];
        s2 += u.metrics[i] * u.metrics[i];
        ++k;
      }
    if (k == 0) continue;
    const double mean = s1 / static_cast<double>(k);
    const double sd = k > 1 ? std::sqrt(std::max(0.0, (s2 - k * mean * mean) / static_cast<double>(k - 1))) : kNaN;
    mc[names[i]] = {{"n", k}, {"mean", JsonNumber(mean)}, {"sd", JsonNumber(sd)},
                    {"rms", JsonNumber(std::sqrt(s2 / static_cast<double>(k)))}};
  }
  if (!mc.empty()) j["truth_errors"] = mc;
  return j.dump(1) + "\n";
}

std::string BatchSummary::Table() const {
  std::string s = fmt::format("batch: {} units: {} pass, {} fail, {} error", units.size(), passed, failed, errors);
  if (skipped) s += fmt::format(" ({} done before, skipped)", skipped);
  s += fmt::format("; {} calibrated in {:.1f} s on {} thread{}", calibrated, seconds, jobs, jobs == 1 ? "" : "s");
  if (calibrated > 0 && seconds > 0) s += fmt::format(" ({:.2f} units/s)", static_cast<double>(calibrated) / seconds);
  s += "\n";
  std::size_t shown = 0, bad = 0;
  for (const auto& u : units) {
    if (u.verdict == UnitVerdict::kPass) continue;
    ++bad;
    if (shown++ < 20) s += fmt::format("  {:<16} {:<5} {}\n", u.serial, ToString(u.verdict), u.message);
  }
  if (bad > shown) s += fmt::format("  ... and {} more (summary.csv)\n", bad - shown);
  return s;
}

}  // namespace strapcal
