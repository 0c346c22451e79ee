#include "strapcal/imu_presets.hpp"

#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {
using units::kArcsec;
using units::kDegPerHour;
using units::kDegPerSqrtHour;
using units::kMicroG;

struct Grade {
  double gyro_k, accel_k;                 // nominal |K| (counts per rad/s, counts per m/s^2)
  double gyro_arw, gyro_bi, gyro_rrw;     // rad/sqrt(s), rad/s, rad/s/sqrt(s)
  double accel_vrw, accel_bi, accel_rw;   // m/s^2/sqrt(Hz), m/s^2, m/s^2/sqrt(s)
  double gyro_bias_sd, accel_bias_sd;     // turn-on bias spread (rad/s, m/s^2)
  double sf_sd;                           // scale-factor spread about nominal (1)
  double mis_sd;                          // misalignment angle spread (rad)
  double k2_sd, g_sens_sd;                // 1/(m/s^2), (rad/s)/(m/s^2)
};

TriadModel Nominal(double k, const Eigen::Vector3d& signs) {
  TriadModel t;
  t.scale_factor = k * signs;
  t.bias.setZero();
  t.quantization_counts.setConstant(1.0);
  return t;
}

void SetNoise(TriadModel& t, double wn, double bi, double rw) {
  t.white_noise_density.setConstant(wn);
  t.bias_instability.setConstant(bi);
  t.random_walk.setConstant(rw);
}

Eigen::Matrix3d RandomMisalignment(Rng& rng, double sd) {
  Eigen::Matrix3d e = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) e(i, j) = sd * rng.Gaussian();
  return e;
}

ImuPreset Draw(const std::string& name, const Grade& g, std::uint64_t seed) {
  ImuPreset p;
  p.nominal.name = name;
  const Eigen::Vector3d signs(1, 1, 1);
  p.nominal.gyro = Nominal(g.gyro_k, signs);
  p.nominal.accel = Nominal(g.accel_k, signs);
  SetNoise(p.nominal.gyro, g.gyro_arw, g.gyro_bi, g.gyro_rrw);
  SetNoise(p.nominal.accel, g.accel_vrw, g.accel_bi, g.accel_rw);
  p.truth = p.nominal;
  Rng rng(seed ^ 0x5eed1u);
  for (TriadModel* t : {&p.truth.gyro, &p.truth.accel}) {
    const bool gyro = t == &p.truth.gyro;
    for (int i = 0; i < 3; ++i) {
      t->scale_factor(i) *= 1.0 + g.sf_sd * rng.Gaussian();
      t->bias(i) = t->scale_factor(i) * (gyro ? g.gyro_bias_sd : g.accel_bias_sd) * rng.Gaussian();
    }
    t->misalignment = RandomMisalignment(rng, g.mis_sd);
    if (!gyro)
      for (int i = 0; i < 3; ++i) t->second_order(i) = g.k2_sd * rng.Gaussian();
    if (gyro && g.g_sens_sd > 0)
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) t->g_sensitivity(i, j) = g.g_sens_sd * rng.Gaussian();
  }
  return p;
}

Eigen::Vector3d Vec(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw Error(where + ": expected an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[i].is_number()) throw Error(fmt::format("{}[{}]: expected a number, got {}", where, i, j[i].dump()));
    v(i) = j[i].get<double>();
    if (!std::isfinite(v(i))) throw Error(fmt::format("{}[{}]: not a finite number", where, i));
  }
  return v;
}

Eigen::Matrix3d Mat(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw Error(where + ": expected a 3x3 array (rows)");
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) m.row(i) = Vec(j[i], fmt::format("{}[{}]", where, i)).transpose();
  return m;
}

nlohmann::json J(const Eigen::Vector3d& v) { return {v(0), v(1), v(2)}; }
nlohmann::json J(const Eigen::Matrix3d& m) {
  nlohmann::json r = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) r.push_back(J(Eigen::Vector3d(m.row(i).transpose())));
  return r;
}

}  // namespace

std::vector<std::string> ImuPresetNames() { return {"paper-fog", "nav-fog", "tactical-fog", "mems"}; }

ImuPreset MakeImuPreset(const std::string& name, std::uint64_t seed) {
  if (name == "paper-fog") {
    // Tables 1 and 2 of the paper: K in counts per (deg/h) and counts per m/s^2, B in counts.
    ImuPreset p;
    p.truth.name = p.nominal.name = name;
    TriadModel& g = p.truth.gyro;
    g.scale_factor = Eigen::Vector3d(-652.03979492, -651.92169189, 640.88696289) / kDegPerHour;
    g.bias = Eigen::Vector3d(87.96006012, 8.97042561, 43.89432907);
    SetNoise(g, 0.002 * kDegPerSqrtHour, 0.01 * kDegPerHour, 0.0);
    g.quantization_counts.setConstant(1.0);
    TriadModel& a = p.truth.accel;
    a.scale_factor = Eigen::Vector3d(-1869.28808, -1922.35266, -1984.80529);
    a.bias = Eigen::Vector3d(-81.61205292, 9.62585163, -42.87931824);
    SetNoise(a, 10 * kMicroG, 5 * kMicroG, 0.0);
    a.quantization_counts.setConstant(1.0);
    // Installation errors of a few arcsec, fixed (the paper does not give them).
    g.misalignment << 0, 8, -5, -6, 0, 10, 4, -7, 0;
    g.misalignment *= kArcsec;
    a.misalignment << 0, 6, -9, 5, 0, 7, -4, 8, 0;
    a.misalignment *= kArcsec;
    // Datasheet values: rounded scale factors, zero bias.
    p.nominal = p.truth;
    p.nominal.gyro.scale_factor = Eigen::Vector3d(-650, -650, 640) / kDegPerHour;
    p.nominal.gyro.bias.setZero();
    p.nominal.gyro.misalignment.setZero();
    p.nominal.accel.scale_factor = Eigen::Vector3d(-1870, -1920, -1985);
    p.nominal.accel.bias.setZero();
    p.nominal.accel.misalignment.setZero();
    return p;
  }
  if (name == "nav-fog")
    return Draw(name, {650.0 / kDegPerHour, 1900.0, 0.002 * kDegPerSqrtHour, 0.01 * kDegPerHour, 0.0,
                       10 * kMicroG, 5 * kMicroG, 0.0, 0.1 * kDegPerHour, 2000 * kMicroG, 300e-6, 20 * kArcsec,
                       0.0, 0.0},
                seed);
  if (name == "tactical-fog")
    return Draw(name, {650.0 / kDegPerHour, 1900.0, 0.05 * kDegPerSqrtHour, 0.5 * kDegPerHour, 0.0,
                       50 * kMicroG, 50 * kMicroG, 0.0, 2 * kDegPerHour, 5000 * kMicroG, 1000e-6, 60 * kArcsec,
                       0.0, 0.0},
                seed);
  if (name == "mems")
    // Counts of a 16-bit MEMS part: 131 LSB per deg/s, 16384 LSB per g.
    return Draw(name, {131.0 / units::kDeg, 16384.0 / units::kStandardGravity, 0.3 * kDegPerSqrtHour,
                       5 * kDegPerHour, 0.0, 150 * kMicroG, 300 * kMicroG, 0.0, 0.5 * units::kDeg,
                       30000 * kMicroG, 0.01, 0.3 * units::kDeg, 1e-4, 0.01 * units::kDeg / units::kStandardGravity},
                seed);
  std::string known;
  for (const auto& n : ImuPresetNames()) known += (known.empty() ? "" : ", ") + n;
  throw UsageError(fmt::format("unknown IMU \"{}\"; expected one of {} or a JSON file", name, known));
}

std::string TriadToJson(const TriadModel& m, int indent) {
  nlohmann::json j;
  j["scale_factor"] = J(m.scale_factor);
  j["bias"] = J(m.bias);
  j["misalignment"] = J(m.misalignment);
  j["second_order"] = J(m.second_order);
  j["g_sensitivity"] = J(m.g_sensitivity);
  j["white_noise_density"] = J(m.white_noise_density);
  j["bias_instability"] = J(m.bias_instability);
  j["random_walk"] = J(m.random_walk);
  j["quantization_counts"] = J(m.quantization_counts);
  return j.dump(indent);
}

ImuModel ImuModelFromJsonText(const std::string& text, const std::string& file, const ImuModel& fallback) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, or out_of_range.406 for 1e999
    throw Error(fmt::format("{}: not valid JSON: {}", file, e.what()));
  }
  if (!j.is_object()) throw Error(file + ": expected a JSON object with \"gyro\" and/or \"accel\"");
  ImuModel m = fallback;
  if (j.contains("imu") && j["imu"].is_string()) m.name = j["imu"].get<std::string>();
  if (j.contains("name") && j["name"].is_string()) m.name = j["name"].get<std::string>();
  bool any = false;
  for (const char* key : {"gyro", "accel"}) {
    if (!j.contains(key)) continue;
    any = true;
    const auto& t = j[key];
    const std::string where = fmt::format("{}: {}", file, key);
    if (!t.is_object()) throw Error(where + ": expected an object");
    TriadModel& tm = std::string(key) == "gyro" ? m.gyro : m.accel;
    for (const char* req : {"scale_factor", "bias"})
      if (!t.contains(req)) throw Error(fmt::format("{}: missing \"{}\"", where, req));
    tm.scale_factor = Vec(t["scale_factor"], where + ".scale_factor");
    for (int i = 0; i < 3; ++i)
      if (tm.scale_factor(i) == 0.0)
        throw Error(fmt::format("{}.scale_factor[{}] is zero; a scale factor must be non-zero (counts per {})", where,
                                i, std::string(key) == "gyro" ? "rad/s" : "m/s^2"));
    tm.bias = Vec(t["bias"], where + ".bias");
    if (t.contains("misalignment")) tm.misalignment = Mat(t["misalignment"], where + ".misalignment");
    if (t.contains("second_order")) tm.second_order = Vec(t["second_order"], where + ".second_order");
    if (t.contains("g_sensitivity")) tm.g_sensitivity = Mat(t["g_sensitivity"], where + ".g_sensitivity");
    if (t.contains("white_noise_density"))
      tm.white_noise_density = Vec(t["white_noise_density"], where + ".white_noise_density");
    if (t.contains("bias_instability")) tm.bias_instability = Vec(t["bias_instability"], where + ".bias_instability");
    if (t.contains("random_walk")) tm.random_walk = Vec(t["random_walk"], where + ".random_walk");
    if (t.contains("quantization_counts"))
      tm.quantization_counts = Vec(t["quantization_counts"], where + ".quantization_counts");
  }
  if (!any) throw Error(file + ": holds neither a \"gyro\" nor an \"accel\" object");
  return m;
}

ImuModel LoadTruthForComparison(const std::string& file) {
  const std::string text = ReadFile(file);
  ImuModel m = ImuModelFromJsonText(text, file);
  const nlohmann::json j = nlohmann::json::parse(text);
  for (const char* key : {"gyro", "accel"})
    if (j.contains(key) && j[key].contains("session_bias"))
      (std::string(key) == "gyro" ? m.gyro : m.accel).bias = Vec(j[key]["session_bias"], file + ": " + key + ".session_bias");
  return m;
}

ImuModel LoadImuModel(const std::string& file, const ImuModel& fallback) {
  return ImuModelFromJsonText(ReadFile(file), file, fallback);
}

}  // namespace strapcal
