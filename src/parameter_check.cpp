#include "strapcal/parameter_check.hpp"

#include <fmt/format.h>

#include <Eigen/SVD>
#include <cmath>

#include "strapcal/error.hpp"

namespace strapcal {
namespace {

using Problem = std::optional<ParameterProblem>;

std::string Unit(Sensor s) { return s == Sensor::kGyro ? "rad/s" : "m/s^2"; }

Problem Bad(std::string field, std::string what) { return ParameterProblem{std::move(field), std::move(what)}; }

Problem Finite(const Eigen::MatrixXd& v, const std::string& name) {
  for (int i = 0; i < v.rows(); ++i)
    for (int j = 0; j < v.cols(); ++j)
      if (!std::isfinite(v(i, j)))
        return Bad(v.cols() == 1 ? fmt::format("{}[{}]", name, i) : fmt::format("{}[{}][{}]", name, i, j),
                   fmt::format("{}; expected a finite number", v(i, j)));
  return {};
}

Problem NonNegative(const Eigen::MatrixXd& v, const std::string& name, const std::string& unit, bool nan_ok) {
  for (int i = 0; i < v.rows(); ++i)
    for (int j = 0; j < v.cols(); ++j) {
      const double x = v(i, j);
      if ((std::isnan(x) && nan_ok) || (x >= 0 && std::isfinite(x))) continue;
      return Bad(v.cols() == 1 ? fmt::format("{}[{}]", name, i) : fmt::format("{}[{}][{}]", name, i, j),
                 fmt::format("{:.6g} ({}); expected a finite number >= 0", x, unit));
    }
  return {};
}

Problem Estimates(const Eigen::Vector3d& k, const Eigen::Vector3d& b, const Eigen::Matrix3d& e,
                  const Eigen::Vector3d& k2, Sensor s) {
  const std::string per = "counts per " + Unit(s);
  if (auto p = Finite(k, "scale_factor")) return p;
  for (int i = 0; i < 3; ++i) {
    const double a = std::abs(k(i));
    if (a == 0) return Bad(fmt::format("scale_factor[{}]", i), fmt::format("0 ({}); a scale factor must be non-zero", per));
    if (a < kMinScaleFactor || a > kMaxScaleFactor)
      return Bad(fmt::format("scale_factor[{}]", i),
                 fmt::format("{:.6g} ({}); expected a magnitude from {:g} to {:g}", k(i), per, kMinScaleFactor, kMaxScaleFactor));
  }
  if (auto p = Finite(b, "bias")) return p;
  for (int i = 0; i < 3; ++i)
    if (std::abs(b(i)) > kMaxBiasCounts)
      return Bad(fmt::format("bias[{}]", i), fmt::format("{:.6g} (counts); expected a magnitude up to {:g}", b(i), kMaxBiasCounts));
  if (auto p = Finite(e, "misalignment")) return p;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (std::abs(e(i, j)) > 1)
        return Bad(fmt::format("misalignment[{}][{}]", i, j),
                   fmt::format("{:.6g} (rad); a misalignment is a small angle: expected a magnitude up to 1", e(i, j)));
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(Eigen::Matrix3d::Identity() + e);
  const Eigen::Vector3d sv = svd.singularValues();
  if (!(sv(2) > 1e-6 * sv(0)))
    return Bad("misalignment", "I + E is singular (condition number above 1e6); it must be invertible to turn "
                               "outputs into inputs");
  if (auto p = Finite(k2, "second_order")) return p;
  // x + K2 x^2 is monotonic, so invertible, over |x| <= R when |K2| < 1/(2R).
  const double r = SensorRange(s), limit = 1 / (2 * r);
  for (int i = 0; i < 3; ++i)
    if (std::abs(k2(i)) >= limit)
      return Bad(fmt::format("second_order[{}]", i),
                 fmt::format("{:.6g} (1/({})); x + K2 x^2 cannot be inverted over +-{:g} {}: expected a magnitude below {:.3g}",
                             k2(i), Unit(s), r, Unit(s), limit));
  return {};
}

}  // namespace

double SensorRange(Sensor s) { return s == Sensor::kGyro ? 35.0 : 160.0; }

std::optional<ParameterProblem> CheckTriadModel(const TriadModel& m, Sensor s) {
  if (auto p = Estimates(m.scale_factor, m.bias, m.misalignment, m.second_order, s)) return p;
  if (auto p = Finite(m.g_sensitivity, "g_sensitivity")) return p;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (std::abs(m.g_sensitivity(i, j)) >= 1)
        return Bad(fmt::format("g_sensitivity[{}][{}]", i, j),
                   fmt::format("{:.6g} ((rad/s)/(m/s^2)); expected a magnitude below 1", m.g_sensitivity(i, j)));
  const std::string u = Unit(s);
  if (auto p = NonNegative(m.white_noise_density, "white_noise_density", u + "/sqrt(Hz)", false)) return p;
  if (auto p = NonNegative(m.bias_instability, "bias_instability", u, false)) return p;
  if (auto p = NonNegative(m.random_walk, "random_walk", u + "/sqrt(s)", false)) return p;
  if (auto p = NonNegative(m.quantization_counts, "quantization_counts", "counts", false)) return p;
  // Noise that swamps the range turns every output into saturated integers.
  for (int i = 0; i < 3; ++i)
    for (const auto& [v, name] : {std::pair{m.white_noise_density(i), "white_noise_density"},
                                  std::pair{m.bias_instability(i), "bias_instability"},
                                  std::pair{m.random_walk(i), "random_walk"}})
      if (v > 1e3 * SensorRange(s))
        return Bad(fmt::format("{}[{}]", name, i), fmt::format("{:.6g}; expected at most {:g} (1000 times the sensor's range)",
                                                               v, 1e3 * SensorRange(s)));
  for (int i = 0; i < 3; ++i)
    if (m.quantization_counts(i) > kMaxBiasCounts)
      return Bad(fmt::format("quantization_counts[{}]", i),
                 fmt::format("{:.6g} (counts); expected at most {:g}", m.quantization_counts(i), kMaxBiasCounts));
  return {};
}

std::optional<ParameterProblem> CheckTriadCalibration(const TriadCalibration& c, bool estimates) {
  const std::string per = "counts per " + Unit(c.sensor);
  if (auto p = NonNegative(c.scale_factor_sd, "scale_factor_sd", per, true)) return p;
  if (auto p = NonNegative(c.bias_sd, "bias_sd", "counts", true)) return p;
  if (c.misalignment_sd)
    if (auto p = NonNegative(*c.misalignment_sd, "misalignment_sd", "rad", true)) return p;
  if (c.second_order_sd)
    if (auto p = NonNegative(*c.second_order_sd, "second_order_sd", "1/(" + Unit(c.sensor) + ")", true)) return p;
  if (c.g_sensitivity_sd)
    if (auto p = NonNegative(*c.g_sensitivity_sd, "g_sensitivity_sd_radps_per_mps2", "(rad/s)/(m/s^2)", true)) return p;
  if (c.g_sensitivity) {
    if (c.sensor != Sensor::kGyro)
      return Bad("g_sensitivity_radps_per_mps2", "is a gyro term; an accelerometer calibration cannot hold it");
    if (auto p = Finite(*c.g_sensitivity, "g_sensitivity_radps_per_mps2")) return p;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (std::abs((*c.g_sensitivity)(i, j)) >= 1)
          return Bad(fmt::format("g_sensitivity_radps_per_mps2[{}][{}]", i, j),
                     fmt::format("{:.6g} ((rad/s)/(m/s^2)); expected a magnitude below 1", (*c.g_sensitivity)(i, j)));
  }
  if (!estimates) return {};
  if (auto p = Estimates(c.scale_factor, c.bias, c.misalignment.value_or(Eigen::Matrix3d::Zero()),
                         c.second_order.value_or(Eigen::Vector3d::Zero()), c.sensor))
    return p;
  for (int i = 0; i < 3; ++i)
    if (std::isnan(c.scale_factor_sd(i)) || std::isnan(c.bias_sd(i)))
      return Bad(fmt::format("{}[{}]", std::isnan(c.scale_factor_sd(i)) ? "scale_factor_sd" : "bias_sd", i),
                 "nan; a converged calibration has a 1-sigma for every estimate");
  return {};
}

const TriadCalibration& UsableTriad(const CalibrationResult& r, Sensor s, const std::string& file,
                                    const std::string& purpose) {
  const auto& t = s == Sensor::kGyro ? r.gyro : r.accel;
  if (!t)
    throw Error(fmt::format("{}: holds no {} calibration; {} needs one", file,
                            s == Sensor::kGyro ? "gyro" : "accelerometer", purpose));
  if (!t->converged())
    throw Error(fmt::format("{}: field \"{}.status\": {}; {} needs a converged calibration{}", file, ToString(s),
                            ToString(t->status), purpose, t->message.empty() ? "" : " (" + t->message.substr(0, 200) + ")"));
  return *t;
}

std::optional<ParameterProblem> CheckSite(const Site& s) {
  if (!(std::abs(s.latitude_deg) <= 90))
    return Bad("latitude_deg", fmt::format("{:.6g} (deg); expected -90 to 90", s.latitude_deg));
  if (!(s.height_m >= -12e3 && s.height_m <= 100e3))
    return Bad("height_m", fmt::format("{:.6g} (m); expected -12000 to 100000", s.height_m));
  if (s.gravity_mps2 != 0 && !(s.gravity_mps2 >= 9.0 && s.gravity_mps2 <= 10.5))
    return Bad("gravity_mps2", fmt::format("{:.6g} (m/s^2); expected 9.0 to 10.5 (gravity on the Earth)", s.gravity_mps2));
  if (!(s.earth_rate_radps >= 0 && s.earth_rate_radps < 1e-3))
    return Bad("earth_rate_radps", fmt::format("{:.6g} (rad/s); expected 0 to 0.001", s.earth_rate_radps));
  return {};
}

}  // namespace strapcal
