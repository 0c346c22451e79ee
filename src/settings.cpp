#include "strapcal/settings.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

using nlohmann::json;

const std::vector<std::string> kReaderKeys = {"format",    "delimiter",  "header",      "columns",
                                              "time_unit", "rate_hz",    "gyro_unit",   "accel_unit",
                                              "gyro_scale", "accel_scale", "comment_chars", "skip_bad_lines"};
const std::vector<std::string> kCalibrateKeys = {
    "method",     "sensor",      "model",         "gyro_method", "gyro_bias",      "trim_s",
    "max_iterations", "accept_weak_design", "gravity_mps2", "latitude_deg", "height_m", "accel_calibration",
    "init_s",     "window_samples", "multipliers", "min_duration_s", "edge_trim_s", "min_intervals",
    "samples", "frame", "second_order", "lever_arms"};
const std::vector<std::string> kSimulationKeys = {
    "procedure", "imu",     "seed",   "latitude_deg",    "height_m", "gravity_mps2", "dwell_s",     "rate_hz",
    "placement_error_deg", "turn_rate_deg_s", "turns", "output", "temperature", "slew_rate_deg_s", "min_slew_s",
    "spin_up_s", "temperature_profile", "temperature_c", "ramp_c_per_min"};
const std::vector<std::string> kThermalKeys = {"bias_order", "scale_factor_order", "rate_term", "reference_c",
                                               "margin_c", "group_positions", "temperature_column"};

std::string Prefix(const std::string& where) { return where.empty() ? "" : where + ": "; }

json ParseObject(const std::string& text, const std::string& where, const char* kind) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw UsageError(fmt::format("{}{} settings: not valid JSON: {}", Prefix(where), kind, e.what()));
  }
  if (j.is_null()) return json::object();
  if (!j.is_object())
    throw UsageError(fmt::format("{}{} settings: expected a JSON object of settings, got {}", Prefix(where), kind,
                                 Printable(j.dump(), 60)));
  return j;
}

void CheckKeys(const json& j, const std::vector<std::string>& keys, const std::string& where, const char* kind) {
  for (auto it = j.begin(); it != j.end(); ++it)
    if (std::find(keys.begin(), keys.end(), it.key()) == keys.end()) {
      std::string list;
      for (std::size_t i = 0; i < keys.size(); ++i) list += (i ? ", " : "") + keys[i];
      throw UsageError(fmt::format("{}unknown {} setting \"{}\"; expected one of {}", Prefix(where), kind,
                                   Printable(it.key(), 40), list));
    }
}

// A typed reader of one object's keys, with messages naming the key and its unit.
struct Fields {
  const json& j;
  std::string where;

  const json* Get(const char* key) const {
    const auto it = j.find(key);
    return it == j.end() || it->is_null() ? nullptr : &*it;
  }
  [[noreturn]] void Bad(const char* key, const char* expected, const json& v) const {
    throw UsageError(fmt::format("{}{}: expected {}, got {}", Prefix(where), key, expected, Printable(v.dump(), 60)));
  }
  bool Word(const char* key, std::string* out) const {
    const json* v = Get(key);
    if (!v) return false;
    if (!v->is_string()) Bad(key, "a word (string)", *v);
    *out = v->get<std::string>();
    return true;
  }
  bool Number(const char* key, const char* unit, double* out) const {
    const json* v = Get(key);
    if (!v) return false;
    if (!v->is_number()) Bad(key, fmt::format("a number ({})", unit).c_str(), *v);
    *out = v->get<double>();
    return true;
  }
  bool Number(const char* key, const char* unit, std::optional<double>* out) const {
    double d;
    if (!Number(key, unit, &d)) return false;
    *out = d;
    return true;
  }
  template <typename I>
  bool Integer(const char* key, I* out) const {
    const json* v = Get(key);
    if (!v) return false;
    if (!v->is_number_integer() || (std::is_unsigned_v<I> && v->is_number_integer() && !v->is_number_unsigned() &&
                                    v->get<long long>() < 0))
      Bad(key, std::is_unsigned_v<I> ? "a whole number >= 0" : "a whole number", *v);
    *out = v->get<I>();
    return true;
  }
  bool Flag(const char* key, bool* out) const {
    const json* v = Get(key);
    if (!v) return false;
    if (!v->is_boolean()) Bad(key, "true or false", *v);
    *out = v->get<bool>();
    return true;
  }
};

std::string InDir(const std::string& base_dir, const std::string& file) {
  if (base_dir.empty() || file.empty() || std::filesystem::path(file).is_absolute()) return file;
  return (std::filesystem::path(base_dir) / file).lexically_normal().string();
}

bool IsIn(const std::vector<std::string>& names, const std::string& s) {
  return std::find(names.begin(), names.end(), s) != names.end();
}

}  // namespace

std::vector<std::string> ReaderSettingNames() { return kReaderKeys; }
std::vector<std::string> CalibrateSettingNames() { return kCalibrateKeys; }
std::vector<std::string> SimulationSettingNames() { return kSimulationKeys; }
std::vector<std::string> ThermalSettingNames() { return kThermalKeys; }

void ApplyReaderSettings(const std::string& json_object, const std::string& where, ReaderOptions* o) {
  const json j = ParseObject(json_object, where, "reader");
  CheckKeys(j, kReaderKeys, where, "reader");
  const Fields f{j, where};
  std::string w;
  if (f.Word("format", &w)) o->format = ParseRecordingFormat(w);
  if (f.Word("delimiter", &w)) o->delimiter = ParseDelimiter(w);
  if (const json* v = f.Get("header")) {
    if (v->is_boolean()) o->header = v->get<bool>();
    else if (v->is_string() && (*v == "auto" || *v == "yes" || *v == "no"))
      o->header = *v == "auto" ? std::nullopt : std::optional<bool>(*v == "yes");
    else f.Bad("header", "\"auto\", \"yes\", \"no\", true or false", *v);
  }
  if (const json* v = f.Get("columns")) {
    if (v->is_string()) {
      o->SetColumns(v->get<std::string>());
    } else if (v->is_object()) {
      std::string spec;
      for (auto it = v->begin(); it != v->end(); ++it) {
        if (!it->is_string() && !it->is_number_unsigned()) f.Bad("columns", "header names or 1-based indices", *it);
        spec += fmt::format("{}{}={}", spec.empty() ? "" : ",", it.key(),
                            it->is_string() ? it->get<std::string>() : std::to_string(it->get<unsigned long>()));
      }
      o->SetColumns(spec);
    } else {
      f.Bad("columns", "a column map \"t=time,gx=4\" or an object {\"t\": \"time\", \"gx\": 4}", *v);
    }
  }
  if (f.Word("time_unit", &w)) o->time_unit = ParseTimeUnit(w);
  f.Number("rate_hz", "Hz", &o->rate_hz);
  if (f.Word("gyro_unit", &w)) o->gyro_unit = ParseValueUnit(w);
  if (f.Word("accel_unit", &w)) o->accel_unit = ParseValueUnit(w);
  f.Number("gyro_scale", "1", &o->gyro_scale);
  f.Number("accel_scale", "1", &o->accel_scale);
  f.Word("comment_chars", &o->comment_chars);
  f.Flag("skip_bad_lines", &o->skip_bad_lines);
  if (const std::string e = o->Validate(); !e.empty()) throw UsageError(e);
}

void ApplyCalibrateSettings(const std::string& json_object, const std::string& where, CalibrateOptions* o,
                            const std::string& base_dir) {
  const json j = ParseObject(json_object, where, "calibrate");
  CheckKeys(j, kCalibrateKeys, where, "calibrate");
  const Fields f{j, where};
  std::string w;
  if (f.Word("method", &w)) o->method = ParseMethod(w);
  if (f.Word("sensor", &w)) o->sensor = ParseSensorChoice(w);
  f.Word("model", &o->model);
  if (f.Word("gyro_method", &w)) o->gyro_method = ParseGyroMethod(w);
  if (f.Word("gyro_bias", &w)) o->gyro_bias = ParseGyroBiasMode(w);
  f.Number("trim_s", "s", &o->trim_s);
  f.Integer("max_iterations", &o->max_iterations);
  f.Flag("accept_weak_design", &o->accept_weak_design);
  f.Number("gravity_mps2", "m/s^2", &o->gravity_mps2);
  f.Number("latitude_deg", "deg", &o->latitude_deg);
  f.Number("height_m", "m", &o->height_m);
  if (f.Word("accel_calibration", &w)) {
    const std::string file = InDir(base_dir, w);
    const CalibrationResult prev = LoadCalibration(file);
    if (!prev.accel) throw Error(file + ": holds no accel calibration; --accel-calibration needs one");
    o->accel_calibration = *prev.accel;
  }
  f.Number("init_s", "s", &o->detector.init_s);
  f.Integer("window_samples", &o->detector.window_samples);
  if (const json* v = f.Get("multipliers")) {
    if (!v->is_array() || v->empty()) f.Bad("multipliers", "a list of numbers (1)", *v);
    o->detector.multipliers.clear();
    for (const json& k : *v) {
      if (!k.is_number()) f.Bad("multipliers", "a list of numbers (1)", *v);
      o->detector.multipliers.push_back(k.get<double>());
    }
  }
  f.Number("min_duration_s", "s", &o->detector.min_duration_s);
  f.Number("edge_trim_s", "s", &o->detector.trim_s);
  f.Integer("min_intervals", &o->detector.min_intervals);
  // Method systematic: what the recordings hold (rates | increments), the frame triad, optional states.
  if (f.Word("samples", &w)) o->systematic.samples = ParseSampleOutput(w);
  if (f.Word("frame", &w)) o->systematic.frame = ParseSystematicFrame(w);
  f.Flag("second_order", &o->systematic.second_order);
  f.Flag("lever_arms", &o->systematic.lever_arms);
  if (const std::string e = o->Validate(); !e.empty()) throw UsageError(e);
}

Site SimulationSpec::ResolveSite() const { return Site::At(latitude_deg, height_m, gravity_mps2); }

Procedure SimulationSpec::ResolveProcedure() const {
  if (procedure == "rate") return ProcedurePreset("rate", latitude_deg, units::DegToRad(turn_rate_deg_s), turns);
  return strapcal::ResolveProcedure(procedure, latitude_deg);
}

ImuPreset SimulationSpec::ResolveImu() const {
  namespace fs = std::filesystem;
  if (fs::exists(imu) && !fs::is_directory(imu)) return LoadImuPresetFile(imu);
  return MakeImuPreset(imu, options.seed);
}

void ApplyThermalSettings(const std::string& json_object, const std::string& where, ThermalOptions* o) {
  const json j = ParseObject(json_object, where, "thermal");
  CheckKeys(j, kThermalKeys, where, "thermal");
  const Fields f{j, where};
  // An order: 0, 1, 2 or "auto" (the CLI's words).
  const auto order = [&](const char* key, int* out) {
    const json* v = f.Get(key);
    if (!v) return;
    if (v->is_string() && v->get<std::string>() == "auto") *out = -1;
    else if (v->is_number_integer()) *out = v->get<int>();
    else f.Bad(key, "0, 1, 2 or \"auto\"", *v);
  };
  order("bias_order", &o->bias_order);
  order("scale_factor_order", &o->scale_factor_order);
  f.Flag("rate_term", &o->gyro_rate_term);
  f.Number("reference_c", "deg C", &o->reference_c);
  f.Number("margin_c", "deg C", &o->extrapolation_margin_c);
  f.Integer("group_positions", &o->group_positions);
  f.Word("temperature_column", &o->temperature_column);
  if (const std::string e = o->Validate(); !e.empty()) throw UsageError(e);
}

void ApplySimulationSettings(const std::string& json_object, const std::string& where, SimulationSpec* s,
                             const std::string& base_dir) {
  const json j = ParseObject(json_object, where, "simulation");
  CheckKeys(j, kSimulationKeys, where, "simulation");
  const Fields f{j, where};
  if (f.Word("procedure", &s->procedure) && !IsIn(ProcedurePresetNames(), s->procedure))
    s->procedure = InDir(base_dir, s->procedure);
  if (f.Word("imu", &s->imu) && !IsIn(ImuPresetNames(), s->imu)) s->imu = InDir(base_dir, s->imu);
  f.Integer("seed", &s->options.seed);
  f.Number("latitude_deg", "deg", &s->latitude_deg);
  f.Number("height_m", "m", &s->height_m);
  f.Number("gravity_mps2", "m/s^2", &s->gravity_mps2);
  f.Number("dwell_s", "s", &s->options.dwell_s);
  f.Number("rate_hz", "Hz", &s->options.rate_hz);
  f.Number("placement_error_deg", "deg", &s->options.placement_error_deg);
  f.Number("turn_rate_deg_s", "deg/s", &s->turn_rate_deg_s);
  f.Number("turns", "1", &s->turns);
  std::string w;
  if (f.Word("output", &w)) s->options.output = ParseSampleOutput(w);
  f.Flag("temperature", &s->options.temperature);
  f.Number("slew_rate_deg_s", "deg/s", &s->options.slew_rate_deg_s);
  f.Number("min_slew_s", "s", &s->options.min_slew_s);
  f.Number("spin_up_s", "s", &s->options.spin_up_s);
  if (f.Word("temperature_profile", &w)) s->options.temperature_profile = ParseTemperatureProfile(w);
  f.Number("temperature_c", "deg C", &s->options.temperature_c);
  f.Number("ramp_c_per_min", "deg C per min", &s->options.ramp_c_per_min);
  if (const std::string e = s->options.Validate(); !e.empty()) throw UsageError(e);
  if (!(std::abs(s->latitude_deg) <= 90))
    throw UsageError(fmt::format("invalid option: latitude = {} (deg); expected -90 to 90", s->latitude_deg));
  if (!std::isfinite(s->height_m)) throw UsageError(fmt::format("invalid option: height = {} (m); expected finite", s->height_m));
}

Session SimulateRecording(const SimulationSpec& spec, Recording* rec, SimulationTruth* truth,
                          std::vector<double>* temp_c) {
  if (const std::string e = spec.options.Validate(); !e.empty()) throw UsageError(e);
  const Site site = spec.ResolveSite();
  const Procedure proc = spec.ResolveProcedure();
  const ImuPreset imu = spec.ResolveImu();
  *rec = Recording{};
  if (temp_c) temp_c->clear();
  SimulationTruth tr;
  Session s = Simulate(
      imu, proc, site, spec.options,
      [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double temp) {
        rec->t.push_back(t);
        rec->gyro.push_back(g);
        rec->accel.push_back(a);
        if (temp_c) temp_c->push_back(temp);
      },
      &tr);
  rec->source = fmt::format("simulated {} on {}, seed {}", imu.truth.name, proc.name, spec.options.seed);
  if (truth) *truth = std::move(tr);
  return s;
}

}  // namespace strapcal
