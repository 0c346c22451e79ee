#include "strapcal/calibration_result.hpp"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include <Eigen/Dense>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/units.hpp"
#include "strapcal/parameter_check.hpp"
#include "enum_words.hpp"
#include "json_text.hpp"

namespace strapcal {

namespace {

using nlohmann::json;

constexpr const char* kFailureFormat = "strapcal-calibration-failure";
constexpr CalibrationStatus kStatuses[] = {CalibrationStatus::kNotRun,       CalibrationStatus::kConverged,
                                           CalibrationStatus::kNoConvergence, CalibrationStatus::kRefusedWeakDesign,
                                           CalibrationStatus::kFailedCheck,   CalibrationStatus::kFailed};

// Non-finite numbers are written as the strings "nan", "inf", "-inf".
json Num(double v) {
  if (std::isfinite(v)) return v;
  if (std::isnan(v)) return "nan";
  return v > 0 ? "inf" : "-inf";
}

json Vec(const Eigen::VectorXd& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(Num(v(i)));
  return a;
}

json Mat(const Eigen::MatrixXd& m) {
  json a = json::array();
  for (int i = 0; i < m.rows(); ++i) {
    json row = json::array();
    for (int j = 0; j < m.cols(); ++j) row.push_back(Num(m(i, j)));
    a.push_back(row);
  }
  return a;
}

json TriadToJson(const TriadCalibration& t) {
  json j;
  j["sensor"] = ToString(t.sensor);
  j["model"] = t.model;
  j["scale_factor"] = Vec(t.scale_factor);
  j["bias"] = Vec(t.bias);
  j["scale_factor_sd"] = Vec(t.scale_factor_sd);
  j["bias_sd"] = Vec(t.bias_sd);
  if (t.misalignment) j["misalignment"] = Mat(*t.misalignment);
  if (t.misalignment_sd) j["misalignment_sd"] = Mat(*t.misalignment_sd);
  if (t.second_order) j["second_order"] = Vec(*t.second_order);
  if (t.second_order_sd) j["second_order_sd"] = Vec(*t.second_order_sd);
  j["converged"] = t.converged();
  j["status"] = ToString(t.status);
  if (!t.message.empty()) j["message"] = t.message;
  j["iterations"] = t.iterations;
  j["termination"] = t.termination;
  json tr = json::array();
  for (const IterationTrace& it : t.trace)
    tr.push_back({{"lambda", Vec(it.lambda)}, {"mu", Vec(it.mu)}, {"rms_norm_error", Num(it.rms_norm_error)}});
  j["trace"] = tr;
  json res = json::array();
  for (const PositionResidual& r : t.residuals)
    res.push_back({{"label", r.label},
                   {"norm_before", Num(r.norm_before)},
                   {"norm_after", Num(r.norm_after)},
                   {"sigma", Num(r.sigma)},
                   {"extra", Num(r.extra)}});
  j["residuals"] = res;
  j["chi2"] = {{"value", Num(t.chi2)}, {"dof", t.dof}, {"p_value", Num(t.chi2_p_value)}, {"rejected", t.model_rejected}};
  j["dilution"] = Vec(t.dilution);
  j["condition_number"] = Num(t.condition_number);
  if (t.bound_sd.size()) {  // the Cramér-Rao bound of the correlated noise model and the σ's ratio to it
    j["bound_sd"] = Vec(t.bound_sd);
    j["sigma_to_bound"] = Vec(SigmaToBound(t));
  }
  j["parameter_names"] = t.parameter_names;
  j["covariance"] = Mat(t.covariance);
  if (t.g_sensitivity) j["g_sensitivity_radps_per_mps2"] = Mat(*t.g_sensitivity);
  if (t.g_sensitivity_sd) j["g_sensitivity_sd_radps_per_mps2"] = Mat(*t.g_sensitivity_sd);
  if (t.applied_residual_rms_rad) j["applied_residual_rms_deg"] = Num(*t.applied_residual_rms_rad / units::kDeg);
  if (!t.model_notes.empty()) j["model_notes"] = t.model_notes;
  if (t.time_offset_s) j["time_offset_s"] = Num(*t.time_offset_s);
  if (t.time_offset_sd_s) j["time_offset_sd_s"] = Num(*t.time_offset_sd_s);
  if (!t.turns.empty()) {
    json turns = json::array();
    for (const TurnCheck& c : t.turns)
      turns.push_back({{"label", c.label},
                       {"whole_turns", c.whole_turns},
                       {"axis", Vec(c.axis)},
                       {"angle_deg", Num(c.angle_rad / units::kDeg)},
                       {"angle_sd_deg", Num(c.angle_sd_rad / units::kDeg)}});
    j["turns"] = turns;
  }
  j["warnings"] = t.warnings;
  if (!t.noise_source.empty()) j["noise_source"] = t.noise_source;
  if (!t.noise_model.empty()) j["noise_model"] = t.noise_model;
  if (t.error_floor) {
    const ErrorFloor& e = *t.error_floor;
    j["rest_error_floor"] = {{"value", Num(e.value)}, {"sd", Num(e.sd)}, {"unit", InputUnit(t.sensor)},
                             {"given", e.given}, {"chi2_without", Num(e.chi2_without)},
                             {"p_without", Num(e.p_without)}, {"chi2", Num(e.chi2)}, {"dof", e.dof},
                             {"iterations", e.iterations}};
  }
  return j;
}

// Reader with file + field in every message.
struct Reader {
  const std::string& file;

  [[noreturn]] void Fail(const std::string& field, const std::string& what) const {
    throw Error(fmt::format("{}: field \"{}\": {}", file.empty() ? "<calibration>" : file, field, what));
  }
  const json& Get(const json& j, const std::string& path, const char* key) const {
    if (!j.is_object() || !j.contains(key)) Fail(path + key, "missing");
    return j.at(key);
  }
  double Number(const json& v, const std::string& field) const {
    if (v.is_number()) return v.get<double>();
    if (v.is_string()) {
      const std::string s = v.get<std::string>();
      if (s == "nan") return std::numeric_limits<double>::quiet_NaN();
      if (s == "inf") return std::numeric_limits<double>::infinity();
      if (s == "-inf") return -std::numeric_limits<double>::infinity();
    }
    if (v.is_null()) return std::numeric_limits<double>::quiet_NaN();
    Fail(field, "expected a number, got " + v.dump());
  }
  double Number(const json& j, const std::string& path, const char* key) const {
    return Number(Get(j, path, key), path + key);
  }
  Eigen::VectorXd Vector(const json& v, const std::string& field, int size = -1) const {
    if (!v.is_array()) Fail(field, "expected an array of numbers, got " + v.dump());
    if (size >= 0 && static_cast<int>(v.size()) != size)
      Fail(field, fmt::format("expected {} numbers, got {}", size, v.size()));
    Eigen::VectorXd out(v.size());
    for (std::size_t i = 0; i < v.size(); ++i) out(i) = Number(v[i], fmt::format("{}[{}]", field, i));
    return out;
  }
  Eigen::Vector3d Vec3(const json& j, const std::string& path, const char* key) const {
    return Vector(Get(j, path, key), path + key, 3);
  }
  Eigen::MatrixXd Matrix(const json& v, const std::string& field, int rows = -1, int cols = -1) const {
    if (!v.is_array()) Fail(field, "expected an array of rows, got " + v.dump());
    if (rows >= 0 && static_cast<int>(v.size()) != rows) Fail(field, fmt::format("expected {} rows, got {}", rows, v.size()));
    const int n = static_cast<int>(v.size());
    const int m = n == 0 ? 0 : (v[0].is_array() ? static_cast<int>(v[0].size()) : -1);
    if (m < 0 || (cols >= 0 && m != cols)) Fail(field, fmt::format("expected rows of {} numbers", cols >= 0 ? cols : m));
    Eigen::MatrixXd out(n, m);
    for (int i = 0; i < n; ++i) {
      const Eigen::VectorXd row = Vector(v[i], fmt::format("{}[{}]", field, i), m);
      out.row(i) = row.transpose();
    }
    return out;
  }
  std::string String(const json& j, const std::string& path, const char* key) const {
    const json& v = Get(j, path, key);
    if (!v.is_string()) Fail(path + key, "expected a string, got " + v.dump());
    return v.get<std::string>();
  }
  bool Bool(const json& j, const std::string& path, const char* key) const {
    const json& v = Get(j, path, key);
    if (!v.is_boolean()) Fail(path + key, "expected true or false, got " + v.dump());
    return v.get<bool>();
  }
  int Int(const json& j, const std::string& path, const char* key) const {
    const json& v = Get(j, path, key);
    if (!v.is_number_integer()) Fail(path + key, "expected an integer, got " + v.dump());
    return v.get<int>();
  }
  std::vector<std::string> Strings(const json& j, const std::string& path, const char* key) const {
    std::vector<std::string> out;
    if (!j.contains(key)) return out;
    const json& v = j.at(key);
    if (!v.is_array()) Fail(path + key, "expected an array of strings");
    for (std::size_t i = 0; i < v.size(); ++i) {
      if (!v[i].is_string()) Fail(fmt::format("{}{}[{}]", path, key, i), "expected a string, got " + v[i].dump());
      out.push_back(v[i].get<std::string>());
    }
    return out;
  }

  TriadCalibration Triad(const json& j, const std::string& name) const {
    const std::string p = name + ".";
    if (!j.is_object()) Fail(name, "expected an object");
    TriadCalibration t;
    t.sensor = name == "gyro" ? Sensor::kGyro : Sensor::kAccel;
    t.model = String(j, p, "model");
    t.scale_factor = Vec3(j, p, "scale_factor");
    t.bias = Vec3(j, p, "bias");
    t.scale_factor_sd = Vec3(j, p, "scale_factor_sd");
    t.bias_sd = Vec3(j, p, "bias_sd");
    if (j.contains("misalignment")) t.misalignment = Eigen::Matrix3d(Matrix(j["misalignment"], p + "misalignment", 3, 3));
    if (j.contains("misalignment_sd"))
      t.misalignment_sd = Eigen::Matrix3d(Matrix(j["misalignment_sd"], p + "misalignment_sd", 3, 3));
    if (j.contains("second_order")) t.second_order = Eigen::Vector3d(Vec3(j, p, "second_order"));
    if (j.contains("second_order_sd")) t.second_order_sd = Eigen::Vector3d(Vec3(j, p, "second_order_sd"));
    // "status" since the status enum; older files have "converged" only.
    if (j.contains("status")) {
      try {
        t.status = ParseCalibrationStatus(String(j, p, "status"));
      } catch (const UsageError& e) {
        Fail(p + "status", e.what());
      }
    } else {
      t.status = Bool(j, p, "converged") ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
    }
    if (j.contains("message")) t.message = String(j, p, "message");
    t.iterations = Int(j, p, "iterations");
    t.termination = String(j, p, "termination");
    if (j.contains("trace")) {
      const json& tr = j["trace"];
      if (!tr.is_array()) Fail(p + "trace", "expected an array");
      for (std::size_t i = 0; i < tr.size(); ++i) {
        const std::string q = fmt::format("{}trace[{}].", p, i);
        IterationTrace it;
        it.lambda = Vec3(tr[i], q, "lambda");
        it.mu = Vec3(tr[i], q, "mu");
        it.rms_norm_error = Number(tr[i], q, "rms_norm_error");
        t.trace.push_back(it);
      }
    }
    if (j.contains("residuals")) {
      const json& rs = j["residuals"];
      if (!rs.is_array()) Fail(p + "residuals", "expected an array");
      for (std::size_t i = 0; i < rs.size(); ++i) {
        const std::string q = fmt::format("{}residuals[{}].", p, i);
        PositionResidual r;
        r.label = String(rs[i], q, "label");
        r.norm_before = Number(rs[i], q, "norm_before");
        r.norm_after = Number(rs[i], q, "norm_after");
        r.sigma = Number(rs[i], q, "sigma");
        if (rs[i].contains("extra")) r.extra = Number(rs[i], q, "extra");
        t.residuals.push_back(r);
      }
    }
    const json& c = Get(j, p, "chi2");
    t.chi2 = Number(c, p + "chi2.", "value");
    t.dof = Int(c, p + "chi2.", "dof");
    t.chi2_p_value = Number(c, p + "chi2.", "p_value");
    t.model_rejected = Bool(c, p + "chi2.", "rejected");
    if (j.contains("dilution")) t.dilution = Vector(j["dilution"], p + "dilution");
    if (j.contains("condition_number")) t.condition_number = Number(j, p, "condition_number");
    if (j.contains("bound_sd")) t.bound_sd = Vector(j["bound_sd"], p + "bound_sd");
    t.parameter_names = Strings(j, p, "parameter_names");
    if (j.contains("covariance")) {
      const json& cv = j["covariance"];
      const int n = static_cast<int>(t.parameter_names.size());
      t.covariance = cv.empty() ? Eigen::MatrixXd() : Matrix(cv, p + "covariance", n > 0 ? n : -1, n > 0 ? n : -1);
    }
    if (j.contains("g_sensitivity_radps_per_mps2"))
      t.g_sensitivity = Eigen::Matrix3d(Matrix(j["g_sensitivity_radps_per_mps2"], p + "g_sensitivity_radps_per_mps2", 3, 3));
    if (j.contains("g_sensitivity_sd_radps_per_mps2"))
      t.g_sensitivity_sd =
          Eigen::Matrix3d(Matrix(j["g_sensitivity_sd_radps_per_mps2"], p + "g_sensitivity_sd_radps_per_mps2", 3, 3));
    t.model_notes = Strings(j, p, "model_notes");
    if (j.contains("noise_source")) t.noise_source = String(j, p, "noise_source");
    if (j.contains("noise_model")) t.noise_model = String(j, p, "noise_model");
    if (j.contains("rest_error_floor")) {
      const json& e = j["rest_error_floor"];
      const std::string q = p + "rest_error_floor.";
      ErrorFloor ef;
      ef.value = Number(e, q, "value");
      ef.sd = Number(e, q, "sd");
      if (!(ef.value >= 0)) Fail(q + "value", fmt::format("{:.6g} ({}); expected >= 0", ef.value, InputUnit(t.sensor)));
      ef.given = Bool(e, q, "given");
      ef.chi2_without = Number(e, q, "chi2_without");
      ef.p_without = Number(e, q, "p_without");
      ef.chi2 = Number(e, q, "chi2");
      ef.dof = Int(e, q, "dof");
      ef.iterations = Int(e, q, "iterations");
      t.error_floor = ef;
    }
    if (j.contains("time_offset_s")) t.time_offset_s = Number(j, p, "time_offset_s");
    if (j.contains("time_offset_sd_s")) {
      t.time_offset_sd_s = Number(j, p, "time_offset_sd_s");
      if (!(*t.time_offset_sd_s >= 0) && !std::isnan(*t.time_offset_sd_s))
        Fail(p + "time_offset_sd_s", fmt::format("{:.6g} (s); expected >= 0", *t.time_offset_sd_s));
    }
    if (j.contains("applied_residual_rms_deg")) {
      t.applied_residual_rms_rad = Number(j, p, "applied_residual_rms_deg") * units::kDeg;
      if (!(*t.applied_residual_rms_rad >= 0) && !std::isnan(*t.applied_residual_rms_rad))
        Fail(p + "applied_residual_rms_deg", "expected a number >= 0 (deg)");
    }
    if (j.contains("turns")) {
      const json& ts = j["turns"];
      if (!ts.is_array()) Fail(p + "turns", "expected an array");
      for (std::size_t i = 0; i < ts.size(); ++i) {
        const std::string q = fmt::format("{}turns[{}].", p, i);
        TurnCheck c;
        c.label = String(ts[i], q, "label");
        c.whole_turns = Int(ts[i], q, "whole_turns");
        if (c.whole_turns < 1) Fail(q + "whole_turns", fmt::format("{}; expected N >= 1 (N x 360 deg)", c.whole_turns));
        c.axis = Vec3(ts[i], q, "axis");
        c.angle_rad = Number(ts[i], q, "angle_deg") * units::kDeg;
        c.angle_sd_rad = Number(ts[i], q, "angle_sd_deg") * units::kDeg;
        if (!c.axis.allFinite() || !std::isfinite(c.angle_rad))
          Fail(q + (c.axis.allFinite() ? "angle_deg" : "axis"), "expected finite numbers");
        if (!(c.angle_sd_rad >= 0) && !std::isnan(c.angle_sd_rad))
          Fail(q + "angle_sd_deg", fmt::format("{:.6g} (deg); expected >= 0", c.angle_sd_rad / units::kDeg));
        t.turns.push_back(c);
      }
    }
    t.warnings = Strings(j, p, "warnings");
    if (const auto pr = CheckTriadCalibration(t, t.converged())) Fail(p + pr->field, pr->what);
    return t;
  }
};

// ---------------------------------------------------------------------------
// Reports
// ---------------------------------------------------------------------------
struct Eng {
  const char* unit;     // engineering unit of the input
  double per_si;        // engineering units per SI unit
  const char* bias_unit;
};

Eng EngFor(Sensor s) {
  if (s == Sensor::kGyro) return {"deg/h", 1.0 / units::kDegPerHour, "deg/h"};
  return {"g", 1.0 / units::kStandardGravity, "ug"};
}

double BiasEng(Sensor s, double counts_over_k) {
  return s == Sensor::kGyro ? units::RadpsToDegph(counts_over_k) : units::MpssToMicroG(counts_over_k);
}

double RmsAfter(const TriadCalibration& t) {
  double s = 0;
  for (const PositionResidual& r : t.residuals) s += r.norm_after * r.norm_after;
  return t.residuals.empty() ? 0 : std::sqrt(s / t.residuals.size());
}

std::string BriefLine(const std::string& method, const TriadCalibration& t) {
  std::string bound;
  if (const Eigen::VectorXd r = SigmaToBound(t); r.size())
    bound = fmt::format(", sigma/bound {:.3g} (max)", r.maxCoeff());
  return fmt::format("{} {} {}: {} positions, {} iterations, rms {:.3g} {}, {}{}", method, ToString(t.sensor), t.model,
                     t.residuals.size(), t.iterations, RmsAfter(t),
                     t.model == "rotation-integration" ? "rad" : t.model == "systematic" ? "m/s" : InputUnit(t.sensor),
                     t.termination, bound);
}

std::string TriadReport(const std::string& method, const TriadCalibration& t) {
  const Eng e = EngFor(t.sensor);
  const bool gyro = t.sensor == Sensor::kGyro;
  std::string s;
  s += fmt::format("== {} ({}, model {}) ==\n", ToString(t.sensor), method, t.model);
  s += fmt::format("{}\n", t.termination);
  s += fmt::format("converged: {}, iterations: {}\n", t.converged() ? "yes" : "no", t.iterations);
  if (!t.message.empty()) s += fmt::format("status: {}: {}\n", ToString(t.status), t.message);
  s += fmt::format("{:<5} {:>18} {:>14} {:>18} {:>10} {:>16} {:>14} {:>14} {:>12}\n", "axis",
                   fmt::format("K (counts/{})", InputUnit(t.sensor)), "sd (ppm)",
                   fmt::format("K (counts/{})", e.unit), "B (counts)", "sd B (counts)",
                   fmt::format("B ({})", e.bias_unit), fmt::format("sd B ({})", e.bias_unit), "");
  const char ax[3] = {'x', 'y', 'z'};
  for (int i = 0; i < 3; ++i) {
    const double K = t.scale_factor(i);
    const double ppm = K != 0 ? t.scale_factor_sd(i) / std::abs(K) * 1e6 : 0;
    s += fmt::format("{:<5} {:>18.10g} {:>14.4g} {:>18.10g} {:>10.6g} {:>16.4g} {:>14.6g} {:>14.4g}\n", ax[i], K, ppm,
                     K / e.per_si, t.bias(i), t.bias_sd(i), BiasEng(t.sensor, t.bias(i) / K),
                     BiasEng(t.sensor, t.bias_sd(i) / std::abs(K)));
  }
  if (t.misalignment) {
    s += "misalignment E (arcsec, row = sensor axis; sd in brackets):\n";
    for (int i = 0; i < 3; ++i) {
      s += "  ";
      for (int j = 0; j < 3; ++j) {
        const double sd = t.misalignment_sd ? (*t.misalignment_sd)(i, j) : 0;
        s += fmt::format("{:>10.3f} [{:>7.3f}]", (*t.misalignment)(i, j) / units::kArcsec, sd / units::kArcsec);
      }
      s += "\n";
    }
  }
  if (t.second_order) {
    s += fmt::format("second order K2 (1/{}): ", InputUnit(t.sensor));
    for (int i = 0; i < 3; ++i)
      s += fmt::format("{:.4g} [{:.2g}] ", (*t.second_order)(i), t.second_order_sd ? (*t.second_order_sd)(i) : 0.0);
    s += "\n";
  }
  s += fmt::format("chi2 = {:.4g} with {} dof, p = {:.3g}: {}\n", t.chi2, t.dof, t.chi2_p_value,
                   t.model_rejected ? "MODEL REJECTED (p < 0.01)" : "model accepted");
  if (t.bound_sd.size()) {
    const Eigen::VectorXd ratio = SigmaToBound(t);
    s += "sigma / Cramer-Rao bound of the correlated noise model (docs/theory.md §15.3):";
    for (int i = 0; i < ratio.size(); ++i) {
      const std::string name = i < static_cast<int>(t.parameter_names.size()) ? t.parameter_names[i] : std::to_string(i);
      s += fmt::format(" {}={:.3g}", name, ratio(i));
    }
    s += "\n";
  }
  if (t.dilution.size()) {
    s += fmt::format("dilutions (normalized), condition number {:.3g}:", t.condition_number);
    for (int i = 0; i < t.dilution.size(); ++i) {
      const std::string name = i < static_cast<int>(t.parameter_names.size()) ? t.parameter_names[i] : std::to_string(i);
      s += fmt::format(" {}={:.3g}", name, t.dilution(i));
    }
    s += "\n";
  }
  if (!t.residuals.empty()) {
    // Rotation integration: residuals are gravity-direction angles (rad), shown in deg.
    const bool angle = t.model == "rotation-integration";
    // Systematic: rms zero-velocity innovation per rest, first and last pass, and its predicted 1-sigma (m/s).
    const bool zupt = t.model == "systematic";
    const double f = zupt ? 1e3 : angle ? 1.0 / units::kDeg : gyro ? 1.0 / units::kDegPerHour : 1.0 / units::kMicroG;
    const char* u = zupt ? "mm/s" : angle ? "deg" : gyro ? "deg/h" : "ug";
    if (zupt) s += "rms zero-velocity innovation per rest: first pass (before), last pass (after), predicted (sigma)\n";
    s += fmt::format("{:<10} {:>14} {:>14} {:>12} {:>12}\n", zupt ? "rest" : "position", fmt::format("before ({})", u),
                     fmt::format("after ({})", u), fmt::format("sigma ({})", u), "after/sigma");
    for (const PositionResidual& r : t.residuals)
      s += fmt::format("{:<10} {:>14.4g} {:>14.4g} {:>12.4g} {:>12.3g}\n", r.label, r.norm_before * f, r.norm_after * f,
                       r.sigma * f, r.sigma > 0 ? r.norm_after / r.sigma : 0.0);
    if (t.applied_residual_rms_rad)
      s += fmt::format("gravity-direction residual rms: fitted {:.4g} deg, from the file (its constant bias{}) {:.4g} deg\n",
                       RmsAfter(t) / units::kDeg, t.g_sensitivity ? " and g-sensitivity" : "",
                       *t.applied_residual_rms_rad / units::kDeg);
  }
  if (t.g_sensitivity) {
    s += "g-sensitivity G ((deg/h)/(m/s^2), rate = model(y) - G f; sd in brackets):\n";
    for (int i = 0; i < 3; ++i) {
      s += "  ";
      for (int j = 0; j < 3; ++j)
        s += fmt::format("{:>10.3f} [{:>7.3f}]", (*t.g_sensitivity)(i, j) / units::kDegPerHour,
                         t.g_sensitivity_sd ? (*t.g_sensitivity_sd)(i, j) / units::kDegPerHour : 0.0);
      s += "\n";
    }
  }
  for (const std::string& n : t.model_notes) s += "model: " + n + "\n";
  if (t.error_floor)
    s += fmt::format("error per rest beyond its SEM: {:.4g} ± {:.2g} {} ({}; chi2 {:.4g} without it, {:.4g} with it, {} dof)\n",
                     t.error_floor->value, t.error_floor->sd, InputUnit(t.sensor),
                     t.error_floor->given ? "given" : "fitted", t.error_floor->chi2_without, t.error_floor->chi2,
                     t.error_floor->dof);
  if (!t.noise_source.empty())
    s += "noise of the position means: " + t.noise_source + (t.noise_model.empty() ? "" : ": " + t.noise_model) + "\n";
  for (const std::string& w : t.warnings) s += "warning: " + w + "\n";
  return s;
}

}  // namespace

const char* ToString(CalibrationStatus s) {
  switch (s) {
    case CalibrationStatus::kNotRun: return "not-run";
    case CalibrationStatus::kConverged: return "converged";
    case CalibrationStatus::kNoConvergence: return "no-convergence";
    case CalibrationStatus::kRefusedWeakDesign: return "refused-weak-design";
    case CalibrationStatus::kFailedCheck: return "failed-check";
    case CalibrationStatus::kFailed: return "failed";
  }
  return "?";
}

CalibrationStatus ParseCalibrationStatus(const std::string& s) {
  return enum_words::Parse(s, kStatuses, "status", true);
}

Eigen::VectorXd SigmaToBound(const TriadCalibration& c) {
  const Eigen::Index n = c.bound_sd.size();
  if (n == 0 || c.covariance.rows() != n) return {};
  Eigen::VectorXd r(n);
  for (Eigen::Index i = 0; i < n; ++i)
    r(i) = c.bound_sd(i) > 0 ? std::sqrt(std::max(0.0, c.covariance(i, i))) / c.bound_sd(i) : 0.0;
  return r;
}

Eigen::Vector3d CalibratedInput(const TriadCalibration& c, const Eigen::Vector3d& y) {
  Eigen::Vector3d x = (y - c.bias).cwiseQuotient(c.scale_factor);
  if (c.second_order) {
    for (int i = 0; i < 3; ++i) {
      const double q = (*c.second_order)(i);
      if (q != 0) {
        const double disc = 1 + 4 * q * x(i);
        if (disc >= 0) x(i) = 2 * x(i) / (1 + std::sqrt(disc));  // root of q x² + x - z = 0 near z
      }
    }
  }
  if (c.misalignment) return (Eigen::Matrix3d::Identity() + *c.misalignment).partialPivLu().solve(x);
  return x;
}

void ApplyCalibration(const TriadCalibration* gyro, const TriadCalibration* accel, const Eigen::Vector3d& y_gyro,
                      const Eigen::Vector3d& y_accel, Eigen::Vector3d* rate, Eigen::Vector3d* specific_force) {
  const Eigen::Vector3d f = accel ? CalibratedInput(*accel, y_accel) : y_accel;
  Eigen::Vector3d w = gyro ? CalibratedInput(*gyro, y_gyro) : y_gyro;
  if (gyro && gyro->g_sensitivity) w -= *gyro->g_sensitivity * f;
  *rate = w;
  *specific_force = f;
}

std::string CalibrationResult::BriefReport() const {
  std::string s;
  if (gyro) s += BriefLine(method, *gyro) + "\n";
  if (accel) s += BriefLine(method, *accel) + "\n";
  if (!gyro && !accel) s = method + ": no triad calibrated\n";
  return s;
}

std::pair<double, std::string> StateTermEngineeringUnit(const std::string& unit) {
  if (unit == "rad/s") return {1.0 / units::kDegPerHour, "deg/h"};
  if (unit == "m/s^2") return {1.0 / units::kMicroG, "ug"};
  if (unit == "1") return {1e6, "ppm"};
  if (unit == "rad") return {1.0 / units::kArcsec, "arcsec"};
  if (unit == "1/(m/s^2)") return {units::kStandardGravity / 1e-6, "ug/g^2"};
  if (unit == "m") return {1e3, "mm"};
  return {1.0, unit};
}

std::string StateTraceToCsv(const StateTrace& st) {
  std::string s = "t (s)";
  std::vector<double> f(st.terms.size(), 1.0);
  for (std::size_t i = 0; i < st.terms.size(); ++i) {
    const auto [scale, unit] = StateTermEngineeringUnit(i < st.units.size() ? st.units[i] : "");
    f[i] = scale;
    s += fmt::format(",{} sd ({})", st.terms[i], unit);
  }
  s += "\n";
  for (std::size_t r = 0; r < st.t_s.size(); ++r) {
    s += fmt::format("{:.6f}", st.t_s[r]);
    for (std::size_t i = 0; i < st.terms.size(); ++i)
      s += fmt::format(",{:.6g}", st.sd_vs_time(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(i)) * f[i]);
    s += "\n";
  }
  return s;
}

std::string CalibrationResult::FullReport() const {
  std::string s = fmt::format("strapcal calibration, method {}\n", method);
  if (!source.empty()) s += fmt::format("source: {}\n", source);
  s += fmt::format("site: latitude {:.6f} deg, height {:.1f} m, g {:.7f} m/s^2{}, Earth rate {:.8g} rad/s\n",
                   site.latitude_deg, site.height_m, site.gravity_mps2, site.gravity_measured ? " (measured)" : "",
                   site.earth_rate_radps);
  if (procedure) {
    s += fmt::format("procedure: {} ({}): {}\n", procedure->name, procedure->recognized ? "recognised" : "named",
                     procedure->reason);
    if (!procedure->accel_method.empty()) s += "  accelerometers: " + procedure->accel_method + "\n";
    if (!procedure->gyro_method.empty()) s += "  gyros: " + procedure->gyro_method + "\n";
    for (const std::string& l : procedure->left_out) s += "  left out: " + l + "\n";
  }
  if (gyro) s += TriadReport(method, *gyro);
  if (gyro)
    for (const TurnCheck& c : gyro->turns)
      s += fmt::format("  whole turn {}: {} x 360 deg, calibrated {:.3f} +- {:.3f} deg about [{:.3f} {:.3f} {:.3f}]\n",
                       c.label, c.whole_turns, c.angle_rad / units::kDeg, c.angle_sd_rad / units::kDeg, c.axis(0),
                       c.axis(1), c.axis(2));
  if (accel) s += TriadReport(method, *accel);
  if (state_trace) {
    const StateTrace& st = *state_trace;
    s += fmt::format("filter terms ({}, value [1-sigma] prior 1-sigma; scale factors relative to the prior's):\n",
                     st.terms.size());
    for (std::size_t i = 0; i < st.terms.size(); ++i) {
      const auto [f, u] = StateTermEngineeringUnit(st.units[i]);
      const Eigen::Index k = static_cast<Eigen::Index>(i);
      s += fmt::format("  {:<26} {:>12.4g} [{:>9.3g}] {:>9.3g} {}\n", st.terms[i], st.value(k) * f, st.sd(k) * f,
                       st.prior_sd(k) * f, u);
    }
  }
  for (const std::string& w : warnings) s += "warning: " + w + "\n";
  return s;
}

std::string ToJson(const CalibrationResult& r) {
  json j;
  j["format"] = "strapcal-calibration";
  j["version"] = 1;
  j["method"] = r.method;
  j["source"] = r.source;
  j["site"] = {{"latitude_deg", Num(r.site.latitude_deg)},
               {"height_m", Num(r.site.height_m)},
               {"gravity_mps2", Num(r.site.gravity_mps2)},
               {"earth_rate_radps", Num(r.site.earth_rate_radps)},
               {"gravity_measured", r.site.gravity_measured}};
  if (r.gyro) j["gyro"] = TriadToJson(*r.gyro);
  if (r.accel) j["accel"] = TriadToJson(*r.accel);
  j["warnings"] = r.warnings;
  j["status"] = ToString(r.status);
  if (!r.positions.empty()) j["positions"] = r.positions;
  if (r.procedure)
    j["procedure"] = {{"name", r.procedure->name},          {"recognized", r.procedure->recognized},
                      {"reason", r.procedure->reason},      {"accel_method", r.procedure->accel_method},
                      {"gyro_method", r.procedure->gyro_method}, {"left_out", r.procedure->left_out}};
  if (r.state_trace) {
    const StateTrace& st = *r.state_trace;
    json rows = json::array();
    for (Eigen::Index k = 0; k < st.sd_vs_time.rows(); ++k) {
      json row = json::array();
      for (Eigen::Index i = 0; i < st.sd_vs_time.cols(); ++i) row.push_back(Num(st.sd_vs_time(k, i)));
      rows.push_back(row);
    }
    auto vec = [](const Eigen::VectorXd& v) {
      json a = json::array();
      for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(Num(v(i)));
      return a;
    };
    j["state_trace"] = {{"terms", st.terms}, {"units", st.units},     {"value", vec(st.value)}, {"sd", vec(st.sd)},
                        {"prior_sd", vec(st.prior_sd)}, {"t_s", st.t_s}, {"sd_vs_time", rows}};
  }
  return j.dump(2) + "\n";
}

CalibrationResult CalibrationFromJson(const std::string& text, const std::string& file) {
  const json j = json_text::Parse(text, file.empty() ? "<calibration>" : file);
  Reader rd{file};
  if (!j.is_object()) rd.Fail("format", "expected a JSON object at the top level");
  if (rd.String(j, "", "format") != "strapcal-calibration")
    rd.Fail("format", "expected \"strapcal-calibration\", got " + j["format"].dump());
  const int version = rd.Int(j, "", "version");
  if (version != 1) rd.Fail("version", fmt::format("unsupported version {}; expected 1", version));
  CalibrationResult r;
  r.method = rd.String(j, "", "method");
  if (j.contains("source") && j["source"].is_string()) r.source = j["source"].get<std::string>();
  const json& site = rd.Get(j, "", "site");
  r.site.latitude_deg = rd.Number(site, "site.", "latitude_deg");
  r.site.height_m = rd.Number(site, "site.", "height_m");
  r.site.gravity_mps2 = rd.Number(site, "site.", "gravity_mps2");
  if (site.contains("earth_rate_radps")) r.site.earth_rate_radps = rd.Number(site, "site.", "earth_rate_radps");
  if (site.contains("gravity_measured")) r.site.gravity_measured = rd.Bool(site, "site.", "gravity_measured");
  if (const auto pr = CheckSite(r.site)) rd.Fail("site." + pr->field, pr->what);
  if (j.contains("gyro")) r.gyro = rd.Triad(j["gyro"], "gyro");
  if (j.contains("accel")) r.accel = rd.Triad(j["accel"], "accel");
  r.warnings = rd.Strings(j, "", "warnings");
  r.positions = rd.Strings(j, "", "positions");
  if (j.contains("procedure")) {
    const json& pj = j["procedure"];
    if (!pj.is_object()) rd.Fail("procedure", "expected an object");
    ProcedureReport pr;
    pr.name = rd.String(pj, "procedure.", "name");
    pr.recognized = rd.Bool(pj, "procedure.", "recognized");
    pr.reason = rd.String(pj, "procedure.", "reason");
    pr.accel_method = rd.String(pj, "procedure.", "accel_method");
    pr.gyro_method = rd.String(pj, "procedure.", "gyro_method");
    pr.left_out = rd.Strings(pj, "procedure.", "left_out");
    r.procedure = pr;
  }
  if (j.contains("state_trace")) {
    const json& sj = j["state_trace"];
    if (!sj.is_object()) rd.Fail("state_trace", "expected an object");
    StateTrace st;
    st.terms = rd.Strings(sj, "state_trace.", "terms");
    st.units = rd.Strings(sj, "state_trace.", "units");
    const int n = static_cast<int>(st.terms.size());
    if (static_cast<int>(st.units.size()) != n)
      rd.Fail("state_trace.units", fmt::format("expected {} units, one per term, got {}", n, st.units.size()));
    st.value = rd.Vector(rd.Get(sj, "state_trace.", "value"), "state_trace.value", n);
    st.sd = rd.Vector(rd.Get(sj, "state_trace.", "sd"), "state_trace.sd", n);
    st.prior_sd = rd.Vector(rd.Get(sj, "state_trace.", "prior_sd"), "state_trace.prior_sd", n);
    const Eigen::VectorXd t = rd.Vector(rd.Get(sj, "state_trace.", "t_s"), "state_trace.t_s");
    st.t_s.assign(t.data(), t.data() + t.size());
    st.sd_vs_time.resize(0, n);
    if (t.size() > 0)
      st.sd_vs_time = rd.Matrix(rd.Get(sj, "state_trace.", "sd_vs_time"), "state_trace.sd_vs_time",
                                static_cast<int>(t.size()), n);
    r.state_trace = st;
  }
  if (j.contains("status")) {
    try {
      r.status = ParseCalibrationStatus(rd.String(j, "", "status"));
    } catch (const UsageError& e) {
      rd.Fail("status", e.what());
    }
  } else {
    r.status = CalibrationStatus::kConverged;
    for (const auto* t : {&r.gyro, &r.accel})
      if (*t && !(*t)->converged()) r.status = (*t)->status;
  }
  r.message = "";
  return r;
}

CalibrationResult LoadCalibration(const std::string& file) { return CalibrationFromJson(ReadFile(file), file); }

std::string ToJson(const CalibrationFailure& f) {
  json j = {{"format", kFailureFormat}, {"version", 1},       {"message", f.message},
            {"method", f.method},       {"sensor", f.sensor}, {"source", f.source},
            {"positions", f.positions}, {"status", ToString(f.status)}};
  if (f.site)
    j["site"] = {{"latitude_deg", f.site->latitude_deg},
                 {"height_m", f.site->height_m},
                 {"gravity_mps2", f.site->gravity_mps2},
                 {"earth_rate_radps", f.site->earth_rate_radps}};
  return j.dump(2) + "\n";
}

bool IsCalibrationFailureJson(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  return j.is_object() && j.contains("format") && j["format"] == kFailureFormat;
}

CalibrationFailure CalibrationFailureFromJson(const std::string& text, const std::string& file) {
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw Error(fmt::format("{}: not a JSON object", file));
  if (!j.contains("format") || j["format"] != kFailureFormat)
    throw Error(fmt::format("{}: format: expected \"{}\"", file, kFailureFormat));
  auto str = [&](const char* k) {
    if (!j.contains(k)) return std::string();
    if (!j[k].is_string()) throw Error(fmt::format("{}: {}: expected a string", file, k));
    return j[k].get<std::string>();
  };
  CalibrationFailure f;
  f.message = str("message");
  if (f.message.empty()) throw Error(fmt::format("{}: message: expected a non-empty string", file));
  f.method = str("method");
  f.sensor = str("sensor");
  f.source = str("source");
  if (j.contains("status")) {
    try {
      f.status = ParseCalibrationStatus(str("status"));
    } catch (const Error& e) {
      throw Error(fmt::format("{}: status: {}", file, e.what()));
    }
  }
  if (j.contains("positions")) {
    if (!j["positions"].is_array()) throw Error(fmt::format("{}: positions: expected an array of labels", file));
    for (const auto& p : j["positions"]) {
      if (!p.is_string()) throw Error(fmt::format("{}: positions: expected an array of labels", file));
      f.positions.push_back(p.get<std::string>());
    }
  }
  if (j.contains("site") && j["site"].is_object()) {
    const json& s = j["site"];
    Site site;
    site.latitude_deg = s.value("latitude_deg", 0.0);
    site.height_m = s.value("height_m", 0.0);
    site.gravity_mps2 = s.value("gravity_mps2", 0.0);
    site.earth_rate_radps = s.value("earth_rate_radps", kEarthRate);
    f.site = site;
  }
  return f;
}


}  // namespace strapcal
