#include "strapcal/imu_presets.hpp"

#include <cmath>
#include <filesystem>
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
  // The datasheet's K2 spread is the prior's, not the unit's (its K2 is drawn below).
  p.nominal.accel.second_order_sd.setConstant(g.k2_sd);
  // Likewise the misalignment spread each angle is drawn with (docs/theory.md §15.9).
  for (TriadModel* t : {&p.nominal.gyro, &p.nominal.accel}) {
    t->misalignment_sd.setConstant(g.mis_sd);
    t->misalignment_sd.diagonal().setZero();
  }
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

// Temperature coefficients of a datasheet class (docs/simulator.md#temperature), in
// engineering units: gyro bias (deg/h per deg C, per deg C^2; deg/h per (deg C/s)),
// accel bias (ug per deg C, per deg C^2), scale factors (ppm per deg C, per deg C^2).
struct ThermalClass {
  double gyro_b1_dph, gyro_b2_dph, gyro_rate_dph, gyro_s1, gyro_s2;
  double accel_b1_ug, accel_b2_ug, accel_s1, accel_s2;
};

// Each axis gets the class value times a factor drawn in [0.5, 1.5) with a random
// sign, from a stream of its own: the other drawn parameters keep their values.
void SetThermal(ImuPreset& p, const ThermalClass& c, std::uint64_t seed) {
  Rng rng(seed ^ 0x7e3a5ca1u);
  auto draw = [&rng](double v) { return v * (0.5 + rng.Uniform()) * (rng.Uniform() < 0.5 ? -1.0 : 1.0); };
  TriadThermalTruth& g = p.gyro_thermal;
  TriadThermalTruth& a = p.accel_thermal;
  for (int i = 0; i < 3; ++i) {
    const double kg = p.truth.gyro.scale_factor(i), ka = p.truth.accel.scale_factor(i);
    g.bias_per_c(i) = kg * kDegPerHour * draw(c.gyro_b1_dph);
    g.bias_per_c2(i) = kg * kDegPerHour * draw(c.gyro_b2_dph);
    g.bias_per_c_per_s(i) = kg * kDegPerHour * draw(c.gyro_rate_dph);
    g.scale_factor_ppm_per_c(i) = draw(c.gyro_s1);
    g.scale_factor_ppm_per_c2(i) = draw(c.gyro_s2);
    a.bias_per_c(i) = ka * kMicroG * draw(c.accel_b1_ug);
    a.bias_per_c2(i) = ka * kMicroG * draw(c.accel_b2_ug);
    a.scale_factor_ppm_per_c(i) = draw(c.accel_s1);
    a.scale_factor_ppm_per_c2(i) = draw(c.accel_s2);
  }
}

}  // namespace

bool TriadThermalTruth::any() const {
  return !(bias_per_c.isZero(0) && bias_per_c2.isZero(0) && scale_factor_ppm_per_c.isZero(0) &&
           scale_factor_ppm_per_c2.isZero(0) && bias_per_c_per_s.isZero(0));
}

Eigen::Vector3d TriadThermalTruth::Apply(const Eigen::Vector3d& y, const Eigen::Vector3d& bias, double t_c,
                                         double rate_c_per_s) const {
  const double d = t_c - reference_c;
  const Eigen::Vector3d s = 1e-6 * (scale_factor_ppm_per_c * d + scale_factor_ppm_per_c2 * d * d);
  return bias + bias_per_c * d + bias_per_c2 * d * d + bias_per_c_per_s * rate_c_per_s +
         (y - bias).cwiseProduct(Eigen::Vector3d::Ones() + s);
}

std::vector<std::string> ImuPresetNames() { return {"paper-fog", "nav-fog", "tactical-fog", "mems", "consumer"}; }

void ImuThermalFromJsonText(const std::string& text, const std::string& file, TriadThermalTruth* gyro,
                            TriadThermalTruth* accel) {
  *gyro = {};
  *accel = {};
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: not JSON: {}", file, e.what()));
  }
  if (!j.is_object()) return;
  for (const char* key : {"gyro", "accel"}) {
    if (!j.contains(key) || !j[key].is_object() || !j[key].contains("thermal")) continue;
    const bool is_gyro = key[0] == 'g';
    const nlohmann::json& t = j[key]["thermal"];
    const std::string where = fmt::format("{}: {}.thermal", file, key);
    if (!t.is_object()) throw Error(where + ": expected an object");
    TriadThermalTruth& th = is_gyro ? *gyro : *accel;
    for (auto it = t.begin(); it != t.end(); ++it) {
      const std::string& k = it.key();
      if (k == "reference_c") {
        if (!it->is_number() || !std::isfinite(it->get<double>()) || std::abs(it->get<double>()) > 200)
          throw Error(where + ".reference_c: expected a temperature (deg C), -200 to 200");
        th.reference_c = it->get<double>();
        continue;
      }
      Eigen::Vector3d* v = k == "bias_counts_per_c" ? &th.bias_per_c
                           : k == "bias_counts_per_c2" ? &th.bias_per_c2
                           : k == "scale_factor_ppm_per_c" ? &th.scale_factor_ppm_per_c
                           : k == "scale_factor_ppm_per_c2" ? &th.scale_factor_ppm_per_c2
                           : k == "bias_counts_per_c_per_s" && is_gyro ? &th.bias_per_c_per_s
                                                                       : nullptr;
      if (!v)
        throw Error(fmt::format("{}: unknown key \"{}\"; expected reference_c, bias_counts_per_c, bias_counts_per_c2, "
                                "scale_factor_ppm_per_c, scale_factor_ppm_per_c2{}",
                                where, k, is_gyro ? ", bias_counts_per_c_per_s" : " (the dT/dt term is the gyros')"));
      if (!it->is_array() || it->size() != 3)
        throw Error(fmt::format("{}.{}: expected 3 numbers (x, y, z)", where, k));
      for (std::size_t i = 0; i < 3; ++i) {
        const nlohmann::json& x = (*it)[i];
        if (!x.is_number() || !std::isfinite(x.get<double>()))
          throw Error(fmt::format("{}.{}[{}]: expected a finite number", where, k, i));
        (*v)(static_cast<int>(i)) = x.get<double>();
      }
    }
  }
}

ImuPreset LoadImuPresetFile(const std::string& file) {
  ImuPreset p;
  const std::string text = ReadFile(file);
  p.truth = ImuModelFromJsonText(text, file);
  p.nominal = p.truth;
  if (p.truth.name.empty()) p.truth.name = p.nominal.name = std::filesystem::path(file).stem().string();
  ImuThermalFromJsonText(text, file, &p.gyro_thermal, &p.accel_thermal);
  return p;
}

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
  if (name == "nav-fog") {
    ImuPreset p = Draw(name, {650.0 / kDegPerHour, 1900.0, 0.002 * kDegPerSqrtHour, 0.01 * kDegPerHour, 0.0,
                              10 * kMicroG, 5 * kMicroG, 0.0, 0.1 * kDegPerHour, 2000 * kMicroG, 300e-6, 20 * kArcsec,
                              0.0, 0.0},
                       seed);
    // Navigation FOG (uncompensated coil) and quartz pendulous accelerometers (QA-2000 class).
    SetThermal(p, {0.0005, 5e-6, 0.6, 2.0, 0.01, 20.0, 0.05, 100.0, 0.2}, seed);
    return p;
  }
  if (name == "tactical-fog")
    return Draw(name, {650.0 / kDegPerHour, 1900.0, 0.05 * kDegPerSqrtHour, 0.5 * kDegPerHour, 0.0,
                       50 * kMicroG, 50 * kMicroG, 0.0, 2 * kDegPerHour, 5000 * kMicroG, 1000e-6, 60 * kArcsec,
                       0.0, 0.0},
                seed);
  if (name == "mems") {
    // Counts of a 16-bit MEMS part: 131 LSB per deg/s, 16384 LSB per g.
    ImuPreset p = Draw(name, {131.0 / units::kDeg, 16384.0 / units::kStandardGravity, 0.3 * kDegPerSqrtHour,
                              5 * kDegPerHour, 0.0, 150 * kMicroG, 300 * kMicroG, 0.0, 0.5 * units::kDeg,
                              30000 * kMicroG, 0.01, 0.3 * units::kDeg, 1e-4, 0.01 * units::kDeg / units::kStandardGravity},
                       seed);
    // Consumer/industrial MEMS (BMI088 / ICM-20602 class): 0.015 deg/s per deg C offset drift
    // (54 deg/h per deg C), 0.2 mg per deg C, sensitivity 300 and 20 ppm per deg C.
    SetThermal(p, {54.0, 0.2, 0.0, 300.0, 2.0, 200.0, 1.0, 20.0, 0.2}, seed);
    return p;
  }
  if (name == "consumer")
    // A phone-grade MEMS part (+-500 deg/s, +-4 g): 65.5 LSB per deg/s, 8192 LSB per g, with the
    // g-sensitivity such parts specify, 0.1 (deg/s)/g per entry.
    return Draw(name, {65.5 / units::kDeg, 8192.0 / units::kStandardGravity, 0.5 * kDegPerSqrtHour,
                       10 * kDegPerHour, 0.0, 300 * kMicroG, 500 * kMicroG, 0.0, 1.0 * units::kDeg,
                       40000 * kMicroG, 0.02, 0.5 * units::kDeg, 2e-4, 0.1 * units::kDeg / units::kStandardGravity},
                seed);
  std::string known;
  for (const auto& n : ImuPresetNames()) known += (known.empty() ? "" : ", ") + n;
  throw UsageError(fmt::format("unknown IMU \"{}\"; expected one of {} or a JSON file", name, known));
}

Eigen::Matrix3d TypicalAccelLeverArms(const std::string& name) {
  // Columns: accelerometers x, y, z (mm); each sits on its own face of the
  // block, its proof mass mostly along its own input axis from the centre.
  Eigen::Matrix3d mm;
  if (name == "paper-fog" || name == "nav-fog")
    mm << 30, -5, 5,  //
        5, 30, -5,    //
        -10, -10, 25;
  else if (name == "tactical-fog")
    mm << 15, -3, 3,  //
        3, 15, -3,    //
        -6, -6, 12;
  else if (name == "mems" || name == "consumer")
    mm << 0.3, -0.1, 0.1,  //
        0.1, 0.3, -0.1,    //
        0, 0, 0.2;
  else
    throw UsageError(fmt::format("no typical lever arms for IMU \"{}\"; expected one of paper-fog, nav-fog, "
                                 "tactical-fog, mems, consumer, or give the nine values (mm)",
                                 name));
  return mm * 1e-3;
}

}  // namespace strapcal
