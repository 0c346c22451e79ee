#include "strapcal/sensor_model.hpp"

#include <Eigen/Dense>
#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/parameter_check.hpp"
#include "json_text.hpp"

namespace strapcal {
namespace {

using json_text::Vector3;

Eigen::Matrix3d Mat(const nlohmann::json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw Error(where + ": expected a 3x3 array (rows)");
  Eigen::Matrix3d m;
  for (int i = 0; i < 3; ++i) m.row(i) = Vector3(j[i], fmt::format("{}[{}]", where, i)).transpose();
  return m;
}

nlohmann::json J(const Eigen::Vector3d& v) { return {v(0), v(1), v(2)}; }
nlohmann::json J(const Eigen::Matrix3d& m) {
  nlohmann::json r = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) r.push_back(J(Eigen::Vector3d(m.row(i).transpose())));
  return r;
}

// A prior's misalignment spread (rad): one number for all six angles, or a 3x3
// array with a zero diagonal; spreads >= 0 (docs/theory.md §15.9).
Eigen::Matrix3d MisalignmentSpread(const nlohmann::json& j, const std::string& where) {
  const std::string at = where + ".misalignment_sd";
  Eigen::Matrix3d m;
  if (j.is_number()) {
    m.setConstant(j.get<double>());
    m.diagonal().setZero();
  } else {
    if (!j.is_array() || j.size() != 3)
      throw Error(at + ": expected one spread (rad) for all six angles, or a 3x3 array (rad) with a zero diagonal");
    m = Mat(j, at);
  }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const double v = m(r, c);
      if (!std::isfinite(v) || v < 0)
        throw Error(fmt::format("{}[{}][{}] = {}: expected a spread >= 0 (rad)", at, r, c, v));
      if (r == c && v != 0)
        throw Error(fmt::format("{}[{}][{}] = {}: expected 0 (the diagonal is no angle; rad)", at, r, c, v));
      if (v > 0.1)
        throw Error(fmt::format("{}[{}][{}] = {} rad: expected at most 0.1 rad (5.7 deg; a spread in rad, not deg)",
                                at, r, c, v));
    }
  return m;
}

}  // namespace


const char* ToString(Sensor s) { return s == Sensor::kGyro ? "gyro" : "accel"; }
const char* InputUnit(Sensor s) { return s == Sensor::kGyro ? "rad/s" : "m/s^2"; }

Eigen::Vector3d TriadModel::Output(const Eigen::Vector3d& u, const Eigen::Vector3d& f) const {
  const Eigen::Vector3d sensed = (Eigen::Matrix3d::Identity() + misalignment) * u +
                                 second_order.cwiseProduct(u.cwiseProduct(u)) + g_sensitivity * f;
  return scale_factor.cwiseProduct(sensed) + bias;
}

Eigen::Vector3d TriadModel::Input(const Eigen::Vector3d& y) const {
  return (Eigen::Matrix3d::Identity() + misalignment)
      .partialPivLu()
      .solve((y - bias).cwiseQuotient(scale_factor));
}

TriadModel TriangularEquivalent(const TriadModel& m) {
  // M maps counts to input: u = M (y - B). Write M = Q R (R upper triangular),
  // with the signs of R's diagonal those of 1/K, so Q is a proper rotation.
  const Eigen::Matrix3d M =
      (Eigen::Matrix3d::Identity() + m.misalignment).inverse() * m.scale_factor.cwiseInverse().asDiagonal();
  Eigen::HouseholderQR<Eigen::Matrix3d> qr(M);
  Eigen::Matrix3d R = qr.matrixQR().triangularView<Eigen::Upper>();
  for (int i = 0; i < 3; ++i) {
    const double want = m.scale_factor(i) > 0 ? 1.0 : -1.0;
    if (R(i, i) * want < 0) R.row(i) *= -1.0;
  }
  TriadModel out = m;
  const Eigen::Vector3d s = R.diagonal();             // 1/K'
  const Eigen::Matrix3d T = R * s.cwiseInverse().asDiagonal();  // unit upper triangular
  out.scale_factor = s.cwiseInverse();
  out.misalignment = T.inverse() - Eigen::Matrix3d::Identity();
  for (int i = 0; i < 3; ++i) out.misalignment(i, i) = 0.0;
  return out;
}

std::string TriadToJson(const TriadModel& m, int indent) {
  nlohmann::json j;
  j["scale_factor"] = J(m.scale_factor);
  j["bias"] = J(m.bias);
  j["misalignment"] = J(m.misalignment);
  j["second_order"] = J(m.second_order);
  if (!m.second_order_sd.isZero(0)) j["second_order_sd"] = J(m.second_order_sd);
  if (!m.misalignment_sd.isZero(0)) j["misalignment_sd"] = J(m.misalignment_sd);
  j["g_sensitivity"] = J(m.g_sensitivity);
  j["white_noise_density"] = J(m.white_noise_density);
  j["bias_instability"] = J(m.bias_instability);
  j["random_walk"] = J(m.random_walk);
  j["quantization_counts"] = J(m.quantization_counts);
  return j.dump(indent);
}

ImuModel ImuModelFromJsonText(const std::string& text, const std::string& file, const ImuModel& fallback) {
  const nlohmann::json j = json_text::Parse(text, file);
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
    tm.scale_factor = Vector3(t["scale_factor"], where + ".scale_factor");
    tm.bias = Vector3(t["bias"], where + ".bias");
    if (t.contains("misalignment")) tm.misalignment = Mat(t["misalignment"], where + ".misalignment");
    if (t.contains("second_order")) tm.second_order = Vector3(t["second_order"], where + ".second_order");
    if (t.contains("second_order_sd")) {
      tm.second_order_sd = Vector3(t["second_order_sd"], where + ".second_order_sd");
      if (!(tm.second_order_sd.array() >= 0).all())
        throw Error(fmt::format("{}.second_order_sd: expected three spreads >= 0 (1/(m/s^2))", where));
    }
    if (t.contains("misalignment_sd")) tm.misalignment_sd = MisalignmentSpread(t["misalignment_sd"], where);
    if (t.contains("g_sensitivity")) tm.g_sensitivity = Mat(t["g_sensitivity"], where + ".g_sensitivity");
    if (t.contains("white_noise_density"))
      tm.white_noise_density = Vector3(t["white_noise_density"], where + ".white_noise_density");
    if (t.contains("bias_instability")) tm.bias_instability = Vector3(t["bias_instability"], where + ".bias_instability");
    if (t.contains("random_walk")) tm.random_walk = Vector3(t["random_walk"], where + ".random_walk");
    if (t.contains("quantization_counts"))
      tm.quantization_counts = Vector3(t["quantization_counts"], where + ".quantization_counts");
    // truth.json's bias of this session (read by compare): checked wherever the file is read, never ignored unread.
    if (t.contains("session_bias")) Vector3(t["session_bias"], where + ".session_bias");
    if (const auto p = CheckTriadModel(tm, std::string(key) == "gyro" ? Sensor::kGyro : Sensor::kAccel))
      throw Error(fmt::format("{}.{} = {}", where, p->field, p->what));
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
      (std::string(key) == "gyro" ? m.gyro : m.accel).bias = Vector3(j[key]["session_bias"], file + ": " + key + ".session_bias");
  return m;
}

ImuModel LoadImuModel(const std::string& file, const ImuModel& fallback) {
  return ImuModelFromJsonText(ReadFile(file), file, fallback);
}

}  // namespace strapcal
