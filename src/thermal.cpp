#include "strapcal/thermal.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/session.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/units.hpp"
#include <tuple>

namespace strapcal {
namespace {

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The chi-square 1-dof quantile for a tail probability p, by bisection on Chi2PValue.
double Chi2Quantile1(double p) {
  double lo = 0, hi = 200;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (Chi2PValue(mid, 1) > p ? lo : hi) = mid;
  }
  return hi;
}

const char* AxisName(int i) { return i == 0 ? "x" : i == 1 ? "y" : "z"; }

}  // namespace

// ---- reading the temperature

TemperatureSeries ReadTemperatureColumn(const std::string& file, const ReaderOptions& ro, const std::string& column) {
  if (ro.header && !*ro.header)
    throw UsageError(fmt::format("{}: the temperature column \"{}\" is found by its header name; the file is read "
                                 "without a header (--header false)", file, column));
  TableReader tr(file, ro.delimiter, std::optional<bool>(true), ro.comment_chars, ro.chunk_bytes);
  const auto& h = tr.header();
  int temp_field = -1, time_field = -1;
  const bool has_time = ro.HasTimeColumn();
  for (std::size_t f = 0; f < h.size(); ++f) {
    const std::string n = Lower(h[f]);
    if (n == Lower(column)) temp_field = static_cast<int>(f);
    if (has_time) {
      if (!ro.columns[0].empty() ? n == Lower(ro.columns[0]) || ro.columns[0] == std::to_string(f + 1)
                                 : (n == "t" || n == "time" || n == "timestamp"))
        time_field = static_cast<int>(f);
    }
  }
  if (temp_field < 0) {
    std::string names;
    for (const auto& n : h) names += (names.empty() ? "" : ", ") + n;
    throw Error(file, tr.header_line(), 0,
                fmt::format("no temperature column \"{}\" (deg C) in the header (columns: {}); a thermal calibration "
                            "needs each sample's temperature: name the column with --temperature-column",
                            column, names));
  }
  if (has_time && time_field < 0)
    throw Error(file, tr.header_line(), 0, "no time column (t, time or timestamp) for the temperature rate; give --rate HZ for a file without one");
  std::vector<int> slots(tr.fields(), -1);
  std::vector<std::string> describe(tr.fields());
  slots[static_cast<std::size_t>(temp_field)] = 0;
  describe[static_cast<std::size_t>(temp_field)] = fmt::format("\"{}\" (temperature, deg C)", h[static_cast<std::size_t>(temp_field)]);
  if (time_field >= 0) {
    slots[static_cast<std::size_t>(time_field)] = 1;
    describe[static_cast<std::size_t>(time_field)] = fmt::format("\"{}\" (time, {})", h[static_cast<std::size_t>(time_field)], ToString(ro.time_unit));
  }
  tr.Select(slots, describe, 2);
  TemperatureSeries s;
  s.source = file;
  const double sec = ro.time_unit == TimeUnit::kSamples ? 1.0 / ro.rate_hz : SecondsPer(ro.time_unit);
  const double* v = nullptr;
  long line = 0;
  std::size_t k = 0;
  while (tr.NextValues(&v, &line)) {
    if (!(v[0] >= -100 && v[0] <= 200))
      throw Error(file, line, 0,  // the field's number is known here, not its character column
                  fmt::format("column {} {}: {} deg C is outside -100 to 200 deg C: not a temperature in deg C? "
                              "(name the column with --temperature-column)", temp_field + 1,
                              describe[static_cast<std::size_t>(temp_field)], v[0]));
    s.temp_c.push_back(v[0]);
    s.t_s.push_back(time_field >= 0 ? v[1] * sec : static_cast<double>(k) / ro.rate_hz);
    ++k;
  }
  if (s.temp_c.empty()) throw Error(file + ": no rows with a temperature");
  return s;
}

void MeasureTemperature(const TemperatureSeries& s, ThermalSession* out) {
  const std::size_t n = s.temp_c.size();
  double mean = 0, tm = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mean += s.temp_c[i];
    tm += s.t_s[i];
  }
  mean /= static_cast<double>(n);
  tm /= static_cast<double>(n);
  double var = 0, stt = 0, sty = 0;
  for (std::size_t i = 0; i < n; ++i) {
    var += (s.temp_c[i] - mean) * (s.temp_c[i] - mean);
    stt += (s.t_s[i] - tm) * (s.t_s[i] - tm);
    sty += (s.t_s[i] - tm) * (s.temp_c[i] - mean);
  }
  out->temperature_c = mean;
  out->temperature_sd_c = n > 1 ? std::sqrt(var / static_cast<double>(n - 1)) : 0.0;
  out->min_c = *std::min_element(s.temp_c.begin(), s.temp_c.end());
  out->max_c = *std::max_element(s.temp_c.begin(), s.temp_c.end());
  out->rate_c_per_s = stt > 0 ? sty / stt : 0.0;
}

// ---- the polynomial

double ThermalPolynomial::Value(double dt, double rate) const {
  double v = 0, p = 1;
  for (int k = 0; k <= order; ++k, p *= dt) v += coefficients(k) * p;
  if (rate_term) v += coefficients(order + 1) * rate;
  return v;
}

double ThermalPolynomial::ValueSd(double dt, double rate) const {
  Eigen::VectorXd g(coefficients.size());
  double p = 1;
  for (int k = 0; k <= order; ++k, p *= dt) g(k) = p;
  if (rate_term) g(order + 1) = rate;
  return std::sqrt(std::max(0.0, g.dot(covariance * g)));
}

Eigen::VectorXd ThermalPolynomial::Sd() const { return covariance.diagonal().cwiseMax(0.0).cwiseSqrt(); }

double ThermalPolynomial::Ppm(int k, double* sd) const {
  if (sd) *sd = 0;
  if (k < 1 || k > order) return 0;
  const double c0 = coefficients(0), ck = coefficients(k);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(coefficients.size());
  g(0) = -1e6 * ck / (c0 * c0);
  g(k) = 1e6 / c0;
  if (sd) *sd = std::sqrt(std::max(0.0, g.dot(covariance * g)));
  return 1e6 * ck / c0;
}

bool ThermalModel::HasRateTerm() const {
  for (const auto* t : {&gyro, &accel})
    if (*t)
      for (const auto& a : (*t)->axes)
        if (a.bias.rate_term || a.scale_factor.rate_term) return true;
  return false;
}

std::string ThermalOptions::Validate() const {
  for (auto [name, v] : {std::pair{"bias order", bias_order}, std::pair{"scale-factor order", scale_factor_order}})
    if (v < -1 || v > 2) return fmt::format("invalid option: thermal {} = {} (1); expected 0, 1, 2 or auto", name, v);
  if (reference_c && !(*reference_c >= -100 && *reference_c <= 200))
    return fmt::format("invalid option: thermal reference = {} (deg C); expected -100 to 200", *reference_c);
  if (!(min_separation_c > 0) || !std::isfinite(min_separation_c))
    return fmt::format("invalid option: thermal min separation = {} (deg C); expected > 0", min_separation_c);
  if (!(min_span_c >= 0) || !std::isfinite(min_span_c))
    return fmt::format("invalid option: thermal min span = {} (deg C); expected >= 0", min_span_c);
  if (!(min_rate_spread_c_per_s > 0) || !std::isfinite(min_rate_spread_c_per_s))
    return fmt::format("invalid option: thermal min rate spread = {} (deg C/s); expected > 0", min_rate_spread_c_per_s);
  if (!(significance > 0 && significance < 1))
    return fmt::format("invalid option: thermal significance = {} (1); expected 0 < p < 1", significance);
  if (!(extrapolation_margin_c >= 0 && extrapolation_margin_c <= 300))  // the whole -100 to 200 deg C domain
    return fmt::format("invalid option: thermal margin = {} (deg C); expected 0 to 300", extrapolation_margin_c);
  if (!(rate_window_s > 0) || !std::isfinite(rate_window_s))
    return fmt::format("invalid option: thermal rate window = {} (s); expected > 0", rate_window_s);
  if (temperature_column.empty()) return "invalid option: temperature column = \"\"; expected a header name";
  if (group_positions < 0 || group_positions > 10000)
    return fmt::format("invalid option: thermal group positions = {} (1); expected 0 (auto) to 10000", group_positions);
  if (ramp_iterations < 0 || ramp_iterations > 10)
    return fmt::format("invalid option: thermal ramp iterations = {} (1); expected 0 to 10", ramp_iterations);
  return "";
}

// ---- design and fit

namespace {
// Distinct temperatures: sorted, a new level wherever the gap to the one before is min_separation_c or more.
int TemperatureLevels(std::vector<double> sorted, double min_separation_c) {
  std::sort(sorted.begin(), sorted.end());
  int levels = sorted.empty() ? 0 : 1;
  for (std::size_t i = 1; i < sorted.size(); ++i) levels += sorted[i] - sorted[i - 1] >= min_separation_c;
  return levels;
}
}  // namespace

std::string ThermalDesignProblem(const std::vector<double>& temps, const std::vector<double>& rates, int order,
                                 bool rate_term, const ThermalOptions& o, const std::string& term) {
  std::vector<double> sorted = temps;
  std::sort(sorted.begin(), sorted.end());
  const int levels = TemperatureLevels(temps, o.min_separation_c);
  std::string list;
  for (double t : sorted) list += fmt::format("{}{:.2f}", list.empty() ? "" : ", ", t);
  const int n_coef = order + 1 + (rate_term ? 1 : 0);
  const char* flag = term.find("scale factor") != std::string::npos ? "--thermal-scale-factor-order" : "--thermal-bias-order";
  if (levels < order + 1)
    return fmt::format("thermal design: the {} of order {} needs sessions at {} temperatures at least {:g} deg C apart; "
                       "the {} session(s) give {} ({} deg C): record a session at another temperature, or ask for {} {}",
                       term, order, order + 1, o.min_separation_c, temps.size(), levels, list, flag, std::max(levels - 1, 0));
  if (order >= 1 && !sorted.empty() && sorted.back() - sorted.front() < o.min_span_c)
    return fmt::format("thermal design: the {} of order {} needs temperatures spanning {:g} deg C at least; the sessions "
                       "span {:.2f} deg C ({} deg C): widen the range, or ask for {} 0",
                       term, order, o.min_span_c, sorted.back() - sorted.front(), list, flag);
  if (static_cast<int>(temps.size()) < n_coef)
    return fmt::format("thermal design: the {} has {} coefficients but only {} sessions", term, n_coef, temps.size());
  if (rate_term) {
    const auto [lo, hi] = std::minmax_element(rates.begin(), rates.end());
    if (rates.empty() || *hi - *lo < o.min_rate_spread_c_per_s)
      return fmt::format("thermal design: the {}'s dT/dt term needs sessions whose temperature rates differ by {:g} deg C/s "
                         "at least; theirs span {:.3g} deg C/s (soak sessions hold one temperature each): add a session "
                         "on a ramp, or drop --thermal-rate-term",
                         term, o.min_rate_spread_c_per_s, rates.empty() ? 0.0 : *hi - *lo);
    if (static_cast<int>(temps.size()) < n_coef + 0)
      return fmt::format("thermal design: the {} with its dT/dt term needs {} sessions", term, n_coef);
  }
  return "";
}

ThermalPolynomial FitThermalPolynomial(const std::vector<double>& temps, const std::vector<double>& rates,
                                       const std::vector<double>& values, const std::vector<double>& sds,
                                       double reference_c, int order, bool rate_term) {
  const int n = static_cast<int>(temps.size());
  const int p = order + 1 + (rate_term ? 1 : 0);
  Eigen::MatrixXd a(n, p);
  Eigen::VectorXd y(n);
  for (int i = 0; i < n; ++i) {
    const double w = 1.0 / sds[static_cast<std::size_t>(i)];
    const double d = temps[static_cast<std::size_t>(i)] - reference_c;
    double pw = 1;
    for (int k = 0; k <= order; ++k, pw *= d) a(i, k) = w * pw;
    if (rate_term) a(i, order + 1) = w * rates[static_cast<std::size_t>(i)];
    y(i) = w * values[static_cast<std::size_t>(i)];
  }
  // Columns scaled to unit norm: dT^2 (deg C^2) and 1 differ by 10^3 and more.
  Eigen::VectorXd scale = a.colwise().norm().transpose();
  for (int k = 0; k < p; ++k) scale(k) = scale(k) > 0 ? 1.0 / scale(k) : 1.0;
  const Eigen::MatrixXd as = a * scale.asDiagonal();
  const Eigen::MatrixXd info = as.transpose() * as;
  const Eigen::MatrixXd info_inv = info.ldlt().solve(Eigen::MatrixXd::Identity(p, p));
  ThermalPolynomial poly;
  poly.order = order;
  poly.rate_term = rate_term;
  poly.coefficients = scale.asDiagonal() * (info_inv * (as.transpose() * y));
  poly.covariance = scale.asDiagonal() * info_inv * scale.asDiagonal();
  poly.chi2 = (y - a * poly.coefficients).squaredNorm();
  poly.dof = n - p;
  poly.p_value = Chi2PValue(poly.chi2, poly.dof);
  return poly;
}

namespace {

// One term of one axis: the asked order, or the lowest whose next order's chi-square drop is not significant.
ThermalPolynomial FitTerm(const std::vector<double>& temps, const std::vector<double>& rates,
                          const std::vector<double>& values, const std::vector<double>& sds, double t0, int asked,
                          bool rate_term, const ThermalOptions& o, const std::string& term, std::string* refused) {
  if (asked >= 0) {
    if (std::string why = ThermalDesignProblem(temps, rates, asked, rate_term, o, term); !why.empty()) {
      *refused = why;
      return {};
    }
    ThermalPolynomial p = FitThermalPolynomial(temps, rates, values, sds, t0, asked, rate_term);
    p.choice = fmt::format("order {} as asked", asked);
    return p;
  }
  if (std::string why = ThermalDesignProblem(temps, rates, 0, rate_term, o, term); !why.empty()) {
    *refused = why;
    return {};
  }
  ThermalPolynomial best = FitThermalPolynomial(temps, rates, values, sds, t0, 0, rate_term);
  best.choice = "order 0: no higher order was significant";
  const double q = Chi2Quantile1(o.significance);
  for (int k = 1; k <= 2; ++k) {
    if (const std::string why = ThermalDesignProblem(temps, rates, k, rate_term, o, term); !why.empty()) {
      best.choice = fmt::format("order {}: order {} is not identified ({})", k - 1, k, why);
      break;
    }
    ThermalPolynomial next = FitThermalPolynomial(temps, rates, values, sds, t0, k, rate_term);
    const double drop = best.chi2 - next.chi2;
    if (!(drop > q)) {
      best.choice = fmt::format("order {}: order {} lowers chi2 by {:.3g}, not significant (p {:.3g} >= {:g})", k - 1, k,
                                drop, Chi2PValue(drop, 1), o.significance);
      break;
    }
    best = next;
    best.choice = fmt::format("order {}: it lowers chi2 by {:.3g} (p {:.3g} < {:g})", k, drop, Chi2PValue(drop, 1),
                              o.significance);
  }
  return best;
}

}  // namespace

ThermalResult FitThermal(const std::vector<ThermalSession>& sessions, const ThermalOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  ThermalResult r;
  r.sessions = sessions;
  if (sessions.size() < 2) {
    r.status = CalibrationStatus::kRefusedWeakDesign;
    r.message = fmt::format("thermal design: {} session(s); a thermal calibration needs sessions at 2 temperatures at "
                            "least (one per soak temperature)", sessions.size());
    return r;
  }
  for (const auto& s : sessions)
    if (s.calibration.status != CalibrationStatus::kConverged) {
      r.status = CalibrationStatus::kFailed;
      r.message = fmt::format("{}: the session's calibration did not converge ({}): {}", s.source,
                              ToString(s.calibration.status), s.calibration.message);
      return r;
    }
  std::vector<double> temps, rates;
  for (const auto& s : sessions) {
    temps.push_back(s.temperature_c);
    rates.push_back(s.rate_c_per_s);
  }
  double mean = 0;
  for (double t : temps) mean += t;
  mean /= static_cast<double>(temps.size());
  ThermalModel& m = r.model;
  m.reference_c = o.reference_c ? *o.reference_c : std::round(mean);
  m.min_c = *std::min_element(temps.begin(), temps.end());
  m.max_c = *std::max_element(temps.begin(), temps.end());
  m.extrapolation_margin_c = o.extrapolation_margin_c;
  m.rate_window_s = o.rate_window_s;
  // The session nearest T0 gives the terms the fit does not (misalignment ...).
  std::size_t nearest = 0;
  for (std::size_t i = 1; i < sessions.size(); ++i)
    if (std::abs(temps[i] - m.reference_c) < std::abs(temps[nearest] - m.reference_c)) nearest = i;
  r.reference = sessions[nearest].calibration;
  r.reference.source = sessions[nearest].source;
  for (Sensor sensor : {Sensor::kGyro, Sensor::kAccel}) {
    bool all = true;
    for (const auto& s : sessions) all = all && (sensor == Sensor::kGyro ? s.calibration.gyro : s.calibration.accel);
    std::optional<TriadCalibration>& ref = sensor == Sensor::kGyro ? r.reference.gyro : r.reference.accel;
    if (!all) {
      if (ref) r.warnings.push_back(fmt::format("the {} were not calibrated in every session: no thermal terms for them, "
                                                "and the file holds none", sensor == Sensor::kGyro ? "gyros" : "accelerometers"));
      ref.reset();
      continue;
    }
    TriadThermal th;
    th.sensor = sensor;
    for (int i = 0; i < 3; ++i) {
      std::vector<double> b, bsd, k, ksd;
      for (const auto& s : sessions) {
        const TriadCalibration& c = sensor == Sensor::kGyro ? *s.calibration.gyro : *s.calibration.accel;
        b.push_back(c.bias(i));
        bsd.push_back(c.bias_sd(i));
        k.push_back(c.scale_factor(i));
        ksd.push_back(c.scale_factor_sd(i));
      }
      for (const auto* sd : {&bsd, &ksd})
        for (std::size_t j = 0; j < sd->size(); ++j)
          if (!((*sd)[j] > 0) || !std::isfinite((*sd)[j])) {
            r.status = CalibrationStatus::kFailed;
            r.message = fmt::format("{}: the {} {} of axis {} has no usable 1-sigma ({}): the thermal fit weighs each "
                                    "session by it", sessions[j].source, ToString(sensor),
                                    sd == &bsd ? "bias" : "scale factor", AxisName(i), (*sd)[j]);
            return r;
          }
      const std::string name = std::string(ToString(sensor)) + " " + AxisName(i);
      std::string refused;
      th.axes[static_cast<std::size_t>(i)].bias =
          FitTerm(temps, rates, b, bsd, m.reference_c, o.bias_order, sensor == Sensor::kGyro && o.gyro_rate_term, o,
                  name + " bias", &refused);
      if (refused.empty())
        th.axes[static_cast<std::size_t>(i)].scale_factor =
            FitTerm(temps, rates, k, ksd, m.reference_c, o.scale_factor_order, false, o, name + " scale factor", &refused);
      if (!refused.empty()) {
        r.status = CalibrationStatus::kRefusedWeakDesign;
        r.message = refused;
        return r;
      }
      for (ThermalPolynomial* p : {&th.axes[static_cast<std::size_t>(i)].bias, &th.axes[static_cast<std::size_t>(i)].scale_factor}) {
        if (p->dof > 0 && p->p_value < o.significance) {
          // The sessions scatter more than their sigma: the coefficients' sigma grow with it (Birge ratio).
          p->covariance *= p->chi2 / p->dof;
          p->scaled = true;
          r.warnings.push_back(fmt::format("{} {}: chi2 {:.3g} for {} dof (p {:.2g}): the sessions scatter more than "
                                           "their sigma say; the coefficients' sigma are scaled by {:.3g}",
                                           name, p == &th.axes[static_cast<std::size_t>(i)].bias ? "bias" : "scale factor",
                                           p->chi2, p->dof, p->p_value, std::sqrt(p->chi2 / p->dof)));
        }
      }
      TriadCalibration& c = *ref;
      c.bias(i) = th.axes[static_cast<std::size_t>(i)].bias.coefficients(0);
      c.bias_sd(i) = th.axes[static_cast<std::size_t>(i)].bias.Sd()(0);
      c.scale_factor(i) = th.axes[static_cast<std::size_t>(i)].scale_factor.coefficients(0);
      c.scale_factor_sd(i) = th.axes[static_cast<std::size_t>(i)].scale_factor.Sd()(0);
    }
    ref->model_notes.push_back(fmt::format(
        "thermal: scale factors and biases are those at the reference {:g} deg C from the fit across {} sessions "
        "({:.1f} to {:.1f} deg C); the other terms are those of {} at {:.2f} deg C",
        m.reference_c, sessions.size(), m.min_c, m.max_c, sessions[nearest].source, temps[nearest]));
    (sensor == Sensor::kGyro ? m.gyro : m.accel) = th;
  }
  if (!m.gyro && !m.accel) {
    r.status = CalibrationStatus::kFailed;
    r.message = "no triad was calibrated in every session: nothing to fit";
    return r;
  }
  // Every term at order 0 because the sessions hold one temperature: the file
  // would apply one session's constants at every temperature of its margin.
  if (TemperatureLevels(temps, o.min_separation_c) < 2) {
    r.status = CalibrationStatus::kRefusedWeakDesign;
    r.message = fmt::format("thermal design: the {} sessions, at {:.2f} to {:.2f} deg C, are one temperature (none "
                            "{:g} deg C or more from the next): no term in temperature can be fitted; record a "
                            "session at another temperature (one temperature is a plain calibrate without --thermal)",
                            sessions.size(), m.min_c, m.max_c, o.min_separation_c);
    return r;
  }
  r.reference.method = "thermal(" + r.reference.method + ")";
  r.status = CalibrationStatus::kConverged;
  r.message.clear();
  return r;
}

ThermalResult CalibrateThermal(const std::vector<std::string>& inputs, const CalibrateOptions& copt,
                               const ThermalOptions& o, const Prior& prior, const ReaderOverride& reader) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (inputs.size() == 1 && IsSessionInput(inputs)) return CalibrateThermalRamp(inputs[0], copt, o, prior, reader);
  if (inputs.size() < 2)
    throw Error(fmt::format("thermal design: {} input(s); --thermal fits across sessions at 2 temperatures at least "
                            "(give each session directory or recording)", inputs.size()));
  for (std::size_t i = 0; i < inputs.size(); ++i)
    for (std::size_t j = 0; j < i; ++j) {
      std::error_code e1, e2;
      const auto a = std::filesystem::weakly_canonical(inputs[i], e1), b = std::filesystem::weakly_canonical(inputs[j], e2);
      if (inputs[i] == inputs[j] || (!e1 && !e2 && a == b))
        throw UsageError(fmt::format("thermal: {} is given twice (inputs {} and {}); each session counts once in the fit: "
                                     "drop the repeat", inputs[i], j + 1, i + 1));
    }
  std::vector<ThermalSession> sessions;
  for (const auto& in : inputs) {
    ThermalSession s;
    s.source = in;
    s.calibration = CalibrateInput({in}, "", copt, prior, reader);
    ReaderOptions ro;
    std::vector<std::string> files = {in};
    if (IsSessionInput({in}) && std::filesystem::exists(in)) {
      const Session session = LoadSession(in);
      files = SessionRecordingFiles(in, session);
      ro = SessionReaderOptions(session);
    }
    if (reader) ro = reader(ro);
    if (files.size() != 1)
      throw Error(fmt::format("{}: a thermal calibration reads the temperature column of a table; the recording is "
                              "{} files (the imu_tk pair has none)", in, files.size()));
    MeasureTemperature(ReadTemperatureColumn(files[0], ro, o.temperature_column), &s);
    sessions.push_back(std::move(s));
  }
  return FitThermal(sessions, o);
}

namespace {

// The smallest period p of the positions' labels (orientation letters, else labels)
// with at least 2 whole passes; 0 when there is none.
int LabelPeriod(const std::vector<SessionPosition>& pos) {
  const auto key = [&](std::size_t i) { return pos[i].orientation.empty() ? pos[i].label : pos[i].orientation; };
  for (std::size_t p = 1; 2 * p <= pos.size(); ++p) {
    bool ok = true;
    for (std::size_t i = 0; ok && i + p < pos.size(); ++i) ok = key(i) == key(i + p) && !key(i).empty();
    if (ok) return static_cast<int>(p);
  }
  return 0;
}

}  // namespace

ThermalResult CalibrateThermalRamp(const std::string& in, const CalibrateOptions& copt, const ThermalOptions& o,
                                   const Prior& prior, const ReaderOverride& reader) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (const std::string e = copt.Validate(); !e.empty()) throw UsageError(e);
  Session session = LoadSession(in);
  const std::vector<std::string> files = SessionRecordingFiles(in, session);
  ReaderOptions ro = SessionReaderOptions(session);
  if (reader) ro = reader(ro);
  if (files.size() != 1)
    throw Error(fmt::format("{}: a thermal calibration reads the temperature column of a table; the recording is "
                            "{} files (the imu_tk pair has none)", in, files.size()));
  const Recording rec = ReadRecording(files, ro);
  const TemperatureSeries ts = ReadTemperatureColumn(files[0], ro, o.temperature_column);
  if (ts.temp_c.size() != rec.size())
    throw Error(fmt::format("{}: {} temperatures for {} samples: each sample needs its temperature (a thermal "
                            "calibration cannot skip bad lines)", files[0], ts.temp_c.size(), rec.size()));
  std::vector<SessionPosition> pos = session.positions;
  for (auto& p : pos) std::tie(p.start_s, p.end_s) = WindowTimes(rec, p);
  std::stable_sort(pos.begin(), pos.end(), [](const auto& a, const auto& b) { return a.start_s < b.start_s; });
  const int g = o.group_positions > 0 ? o.group_positions : LabelPeriod(pos);
  if (g == 0)
    throw Error(fmt::format("{}: one session with --thermal: its {} positions are calibrated in groups at their "
                            "temperatures, but their labels do not repeat (no pass of the procedure to group by): "
                            "give --thermal-group-positions N (positions per group)", in, pos.size()));
  const std::size_t n_groups = pos.size() / static_cast<std::size_t>(g);
  if (n_groups < 2)
    throw Error(fmt::format("thermal design: one session of {} positions in groups of {}: {} group(s); a thermal fit "
                            "needs 2 temperatures at least: record more passes, or give a smaller "
                            "--thermal-group-positions", pos.size(), g, n_groups));
  // Group k: positions [k g, (k + 1) g), the last one taking the remainder; its sample span.
  struct Group {
    std::vector<SessionPosition> positions;
    std::size_t i0 = 0, i1 = 0;  // samples [i0, i1) from its first window's start to its last window's end
    ThermalSession s;
  };
  std::vector<Group> groups(n_groups);
  for (std::size_t k = 0; k < pos.size(); ++k) groups[std::min(k / static_cast<std::size_t>(g), n_groups - 1)].positions.push_back(pos[k]);
  for (Group& gr : groups) {
    gr.i0 = rec.LowerIndex(gr.positions.front().start_s);
    gr.i1 = rec.LowerIndex(gr.positions.back().end_s);
    TemperatureSeries sub;
    for (const auto& p : gr.positions)
      for (std::size_t i = rec.LowerIndex(p.start_s); i < rec.size() && rec.t[i] <= p.end_s; ++i) {
        sub.t_s.push_back(ts.t_s[i]);
        sub.temp_c.push_back(ts.temp_c[i]);
      }
    if (sub.temp_c.empty()) throw Error(fmt::format("{}: the positions {} to {} hold no samples", in, gr.positions.front().label, gr.positions.back().label));
    gr.s.source = fmt::format("{} positions {} ({:.0f} s) to {} ({:.0f} s)", in, gr.positions.front().label,
                              gr.positions.front().start_s, gr.positions.back().label, gr.positions.back().start_s);
    MeasureTemperature(sub, &gr.s);
  }
  // Calibrates every group from `r` and fits across them.
  const auto fit = [&](const Recording& r) {
    std::vector<ThermalSession> sessions;
    for (Group& gr : groups) {
      Session sub = session;
      sub.positions = gr.positions;
      sub.rotations.clear();
      for (const auto& rot : session.rotations) {
        const auto [a, b] = WindowTimes(r, rot);
        if (a >= gr.positions.front().start_s && b <= gr.positions.back().end_s) sub.rotations.push_back(rot);
      }
      gr.s.calibration = Calibrate(sub, r, copt, prior);
      gr.s.calibration.source = gr.s.source;
      sessions.push_back(gr.s);
    }
    return FitThermal(sessions, o);
  };
  ThermalResult res = fit(rec);
  for (int it = 0; it < o.ramp_iterations && res.converged(); ++it) {
    // Every sample of a group brought to the group's temperature by the fit so far.
    std::vector<Eigen::Vector3d> gy(rec.gyro.begin(), rec.gyro.end()), ac(rec.accel.begin(), rec.accel.end());
    for (const Group& gr : groups) {
      const double dg = gr.s.temperature_c - res.model.reference_c, rate = gr.s.rate_c_per_s;
      for (auto [th, y] : {std::pair{&res.model.gyro, &gy}, std::pair{&res.model.accel, &ac}}) {
        if (!*th) continue;
        for (std::size_t i = gr.i0; i < gr.i1; ++i) {
          const double d = ts.temp_c[i] - res.model.reference_c;
          for (int a = 0; a < 3; ++a) {
            const ThermalAxis& ax = (*th)->axes[static_cast<std::size_t>(a)];
            (*y)[i](a) = ((*y)[i](a) - ax.bias.Value(d, rate)) * ax.scale_factor.Value(dg) / ax.scale_factor.Value(d) +
                         ax.bias.Value(dg, rate);
          }
        }
      }
    }
    Recording corrected = rec;
    corrected.gyro = std::move(gy);
    corrected.accel = std::move(ac);
    res = fit(corrected);
  }
  return res;
}

// ---- reports

std::string ThermalResult::BriefReport() const {
  if (!converged()) return fmt::format("thermal: {}: {}\n", ToString(status), message);
  return fmt::format("thermal: {} sessions, {:.1f} to {:.1f} deg C, reference {:g} deg C: {}{}{}\n", sessions.size(),
                     model.min_c, model.max_c, model.reference_c, model.gyro ? "gyro" : "",
                     model.gyro && model.accel ? " and " : "", model.accel ? "accel terms fitted" : " terms fitted");
}

std::string ThermalResult::FullReport() const {
  std::string s = "strapcal thermal calibration\n";
  if (!converged()) return s + fmt::format("status: {}: {}\n", ToString(status), message);
  s += fmt::format("reference T0 {:g} deg C; calibrated range {:.2f} to {:.2f} deg C; apply goes {:g} deg C beyond it\n",
                   model.reference_c, model.min_c, model.max_c, model.extrapolation_margin_c);
  s += "sessions:\n";
  for (const auto& x : sessions)
    s += fmt::format("  {:<40} T {:8.3f} deg C (sd {:.3f}, {:.2f} to {:.2f}), dT/dt {:.3g} deg C/s\n", x.source,
                     x.temperature_c, x.temperature_sd_c, x.min_c, x.max_c, x.rate_c_per_s);
  for (const auto* t : {&model.gyro, &model.accel}) {
    if (!*t) continue;
    const TriadThermal& th = **t;
    s += fmt::format("{}:\n", ToString(th.sensor));
    for (int i = 0; i < 3; ++i) {
      const ThermalAxis& a = th.axes[static_cast<std::size_t>(i)];
      const Eigen::VectorXd bs = a.bias.Sd();
      s += fmt::format("  {} bias: b0 {:.6g} +- {:.3g} counts", AxisName(i), a.bias.coefficients(0), bs(0));
      for (int k = 1; k <= a.bias.order; ++k)
        s += fmt::format(", b{} {:.6g} +- {:.3g} counts/degC{}", k, a.bias.coefficients(k), bs(k), k == 2 ? "^2" : "");
      if (a.bias.rate_term)
        s += fmt::format(", r {:.6g} +- {:.3g} counts/(degC/s)", a.bias.coefficients(a.bias.order + 1), bs(a.bias.order + 1));
      s += fmt::format("; chi2 {:.3g}/{} dof{}; {}\n", a.bias.chi2, a.bias.dof, a.bias.scaled ? " (sigma scaled)" : "",
                       a.bias.choice);
      const Eigen::VectorXd ks = a.scale_factor.Sd();
      s += fmt::format("  {} scale factor: k0 {:.9g} +- {:.3g} counts per {}", AxisName(i), a.scale_factor.coefficients(0),
                       ks(0), InputUnit(th.sensor));
      for (int k = 1; k <= a.scale_factor.order; ++k) {
        double sd = 0;
        const double ppm = a.scale_factor.Ppm(k, &sd);
        s += fmt::format(", s{} {:.4g} +- {:.3g} ppm/degC{}", k, ppm, sd, k == 2 ? "^2" : "");
      }
      s += fmt::format("; chi2 {:.3g}/{} dof{}; {}\n", a.scale_factor.chi2, a.scale_factor.dof,
                       a.scale_factor.scaled ? " (sigma scaled)" : "", a.scale_factor.choice);
    }
  }
  for (const auto& w : warnings) s += "warning: " + w + "\n";
  return s;
}

// ---- JSON

namespace {

nlohmann::json PolyJson(const ThermalPolynomial& p, bool ppm) {
  nlohmann::json j;
  j["order"] = p.order;
  j["rate_term"] = p.rate_term;
  j["coefficients"] = std::vector<double>(p.coefficients.data(), p.coefficients.data() + p.coefficients.size());
  const Eigen::VectorXd sd = p.Sd();
  j["sd"] = std::vector<double>(sd.data(), sd.data() + sd.size());
  nlohmann::json cov = nlohmann::json::array();
  for (int r = 0; r < p.covariance.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (int c = 0; c < p.covariance.cols(); ++c) row.push_back(p.covariance(r, c));
    cov.push_back(row);
  }
  j["covariance"] = cov;
  j["chi2"] = p.chi2;
  j["dof"] = p.dof;
  j["sigma_scaled"] = p.scaled;
  j["choice"] = p.choice;
  if (ppm) {
    nlohmann::json v = nlohmann::json::array(), vs = nlohmann::json::array();
    for (int k = 1; k <= p.order; ++k) {
      double sdk = 0;
      v.push_back(p.Ppm(k, &sdk));
      vs.push_back(sdk);
    }
    j["ppm_per_c_k"] = v;
    j["ppm_per_c_k_sd"] = vs;
  }
  return j;
}

[[noreturn]] void Bad(const std::string& file, const std::string& field, const std::string& what) {
  throw Error(fmt::format("{}: field \"{}\": {}", file, field, what));
}

double Num(const nlohmann::json& j, const std::string& key, const std::string& file, const std::string& path) {
  if (!j.contains(key) || !j[key].is_number()) Bad(file, path + key, "expected a number");
  const double v = j[key].get<double>();
  if (!std::isfinite(v)) Bad(file, path + key, "expected a finite number");
  return v;
}

ThermalPolynomial PolyFromJson(const nlohmann::json& j, const std::string& file, const std::string& path) {
  ThermalPolynomial p;
  if (!j.is_object()) Bad(file, path, "expected an object");
  if (!j.contains("order") || !j["order"].is_number_integer() || j["order"].get<int>() < 0 || j["order"].get<int>() > 2)
    Bad(file, path + ".order", "expected 0, 1 or 2");
  p.order = j["order"].get<int>();
  p.rate_term = j.contains("rate_term") && j["rate_term"].is_boolean() && j["rate_term"].get<bool>();
  const int n = p.order + 1 + (p.rate_term ? 1 : 0);
  if (!j.contains("coefficients") || !j["coefficients"].is_array() || static_cast<int>(j["coefficients"].size()) != n)
    Bad(file, path + ".coefficients", fmt::format("expected {} numbers (order {}{})", n, p.order, p.rate_term ? " and a dT/dt term" : ""));
  p.coefficients.resize(n);
  for (int k = 0; k < n; ++k) {
    const auto& v = j["coefficients"][static_cast<std::size_t>(k)];
    if (!v.is_number() || !std::isfinite(v.get<double>())) Bad(file, path + ".coefficients", "expected finite numbers");
    p.coefficients(k) = v.get<double>();
  }
  p.covariance = Eigen::MatrixXd::Zero(n, n);
  if (j.contains("covariance") && j["covariance"].is_array() && static_cast<int>(j["covariance"].size()) == n)
    for (int r = 0; r < n; ++r)
      for (int c = 0; c < n; ++c) {
        const auto& row = j["covariance"][static_cast<std::size_t>(r)];
        if (row.is_array() && static_cast<int>(row.size()) == n && row[static_cast<std::size_t>(c)].is_number())
          p.covariance(r, c) = row[static_cast<std::size_t>(c)].get<double>();
      }
  if (j.contains("chi2") && j["chi2"].is_number()) p.chi2 = j["chi2"].get<double>();
  if (j.contains("dof") && j["dof"].is_number_integer()) p.dof = j["dof"].get<int>();
  if (j.contains("choice") && j["choice"].is_string()) p.choice = j["choice"].get<std::string>();
  return p;
}

}  // namespace

std::string ToJson(const ThermalResult& r) {
  nlohmann::json j = nlohmann::json::parse(ToJson(r.reference));
  nlohmann::json t;
  const ThermalModel& m = r.model;
  t["reference_c"] = m.reference_c;
  t["valid_range_c"] = {m.min_c, m.max_c};
  t["extrapolation_margin_c"] = m.extrapolation_margin_c;
  t["rate_window_s"] = m.rate_window_s;
  t["units"] = {{"bias", "counts, counts per deg C, counts per deg C^2, then counts per (deg C/s)"},
                {"scale_factor", "counts per unit, counts per unit per deg C, per deg C^2"},
                {"ppm_per_c_k", "ppm per deg C, ppm per deg C^2"}};
  nlohmann::json ss = nlohmann::json::array();
  const auto vec = [](const Eigen::Vector3d& v) { return std::vector<double>{v(0), v(1), v(2)}; };
  for (const auto& s : r.sessions) {
    nlohmann::json e = {{"source", s.source}, {"temperature_c", s.temperature_c}, {"temperature_sd_c", s.temperature_sd_c},
                        {"min_c", s.min_c}, {"max_c", s.max_c}, {"rate_c_per_s", s.rate_c_per_s}};
    // What the fit saw of this session (the report plots it against the curve).
    for (const auto* c : {&s.calibration.gyro, &s.calibration.accel})
      if (*c && ((**c).sensor == Sensor::kGyro ? m.gyro : m.accel))
        e[ToString((**c).sensor)] = {{"bias", vec((**c).bias)}, {"bias_sd", vec((**c).bias_sd)},
                                     {"scale_factor", vec((**c).scale_factor)},
                                     {"scale_factor_sd", vec((**c).scale_factor_sd)}};
    ss.push_back(e);
  }
  t["sessions"] = ss;
  for (const auto* tt : {&m.gyro, &m.accel}) {
    if (!*tt) continue;
    nlohmann::json axes = nlohmann::json::array();
    for (const auto& a : (*tt)->axes) axes.push_back({{"bias", PolyJson(a.bias, false)}, {"scale_factor", PolyJson(a.scale_factor, true)}});
    t[ToString((*tt)->sensor)] = axes;
  }
  if (!r.warnings.empty()) t["warnings"] = r.warnings;
  j["thermal"] = t;
  return j.dump(2) + "\n";
}

std::optional<ThermalModel> ThermalModelFromJsonText(const std::string& text, const std::string& file) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: not JSON: {}", file, e.what()));
  }
  if (!j.is_object() || !j.contains("thermal")) return std::nullopt;
  const nlohmann::json& t = j["thermal"];
  if (!t.is_object()) Bad(file, "thermal", "expected an object");
  ThermalModel m;
  m.reference_c = Num(t, "reference_c", file, "thermal.");
  if (!t.contains("valid_range_c") || !t["valid_range_c"].is_array() || t["valid_range_c"].size() != 2 ||
      !t["valid_range_c"][0].is_number() || !t["valid_range_c"][1].is_number())
    Bad(file, "thermal.valid_range_c", "expected [min, max] (deg C)");
  m.min_c = t["valid_range_c"][0].get<double>();
  m.max_c = t["valid_range_c"][1].get<double>();
  if (!(m.min_c <= m.max_c)) Bad(file, "thermal.valid_range_c", "expected min <= max (deg C)");
  m.extrapolation_margin_c = Num(t, "extrapolation_margin_c", file, "thermal.");
  if (!(m.extrapolation_margin_c >= 0)) Bad(file, "thermal.extrapolation_margin_c", "expected >= 0 (deg C)");
  if (t.contains("rate_window_s")) m.rate_window_s = Num(t, "rate_window_s", file, "thermal.");
  if (!(m.rate_window_s > 0)) Bad(file, "thermal.rate_window_s", "expected > 0 (s)");
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const std::string name = ToString(s);
    if (!t.contains(name)) continue;
    if (!t[name].is_array() || t[name].size() != 3) Bad(file, "thermal." + name, "expected 3 axes");
    TriadThermal th;
    th.sensor = s;
    for (std::size_t i = 0; i < 3; ++i) {
      const std::string p = fmt::format("thermal.{}[{}]", name, i);
      if (!t[name][i].is_object() || !t[name][i].contains("bias") || !t[name][i].contains("scale_factor"))
        Bad(file, p, "expected an object with \"bias\" and \"scale_factor\"");
      th.axes[i].bias = PolyFromJson(t[name][i]["bias"], file, p + ".bias");
      th.axes[i].scale_factor = PolyFromJson(t[name][i]["scale_factor"], file, p + ".scale_factor");
      if (th.axes[i].scale_factor.rate_term) Bad(file, p + ".scale_factor.rate_term", "a scale factor has no dT/dt term");
      if (th.axes[i].scale_factor.coefficients(0) == 0) Bad(file, p + ".scale_factor.coefficients", "k0 = 0");
    }
    (s == Sensor::kGyro ? m.gyro : m.accel) = th;
  }
  if (!m.gyro && !m.accel) Bad(file, "thermal", "holds neither \"gyro\" nor \"accel\" terms");
  if (t.contains("sessions") && t["sessions"].is_array())
    for (std::size_t k = 0; k < t["sessions"].size(); ++k) {
      const nlohmann::json& e = t["sessions"][k];
      const std::string p = fmt::format("thermal.sessions[{}].", k);
      if (!e.is_object()) Bad(file, p.substr(0, p.size() - 1), "expected an object");
      ThermalPoint pt;
      pt.temperature_c = Num(e, "temperature_c", file, p);
      if (e.contains("rate_c_per_s")) pt.rate_c_per_s = Num(e, "rate_c_per_s", file, p);
      for (Sensor sn : {Sensor::kGyro, Sensor::kAccel}) {
        const std::string name = ToString(sn);
        if (!e.contains(name)) continue;
        ThermalPoint::Triad tr;
        for (auto [key, v] : {std::pair{"bias", &tr.bias}, std::pair{"bias_sd", &tr.bias_sd},
                              std::pair{"scale_factor", &tr.scale_factor}, std::pair{"scale_factor_sd", &tr.scale_factor_sd}}) {
          const nlohmann::json& a = e[name].contains(key) ? e[name][key] : nlohmann::json();
          if (!a.is_array() || a.size() != 3 || !a[0].is_number() || !a[1].is_number() || !a[2].is_number())
            Bad(file, p + name + "." + key, "expected 3 numbers");
          for (std::size_t i = 0; i < 3; ++i) (*v)(static_cast<int>(i)) = a[i].get<double>();
        }
        (sn == Sensor::kGyro ? pt.gyro : pt.accel) = tr;
      }
      m.points.push_back(pt);
    }
  return m;
}

std::optional<ThermalModel> LoadThermalModel(const std::string& file) {
  return ThermalModelFromJsonText(ReadFile(file), file);
}

// ---- apply

ThermalCorrector::ThermalCorrector(const ThermalModel& m, std::optional<double> allow)
    : m_(m), margin_c_(allow ? *allow : m.extrapolation_margin_c), has_rate_(m.HasRateTerm()) {}

std::string ThermalCorrector::RangeProblem(double temp_c) const {
  if (temp_c >= m_.min_c - margin_c_ && temp_c <= m_.max_c + margin_c_) return "";
  return fmt::format("temperature {:.3f} deg C is outside the calibrated range {:.2f} to {:.2f} deg C by more than "
                     "the margin {:g} deg C: the thermal terms would be extrapolated; calibrate at this temperature, "
                     "or allow it with --allow-extrapolation-c {:.0f}",
                     temp_c, m_.min_c, m_.max_c, margin_c_,
                     std::ceil(std::max(m_.min_c - temp_c, temp_c - m_.max_c)));
}

void ThermalCorrector::Correct(double t_s, double temp_c, Eigen::Vector3d* y_gyro, Eigen::Vector3d* y_accel) {
  double rate = 0;
  if (has_rate_) {
    // A least-squares slope of T against t over the last rate_window_s (s), by running
    // sums about the first sample (t and T offsets keep the sums well conditioned).
    if (hist_.empty()) origin_ = {t_s, temp_c};
    const double x = t_s - origin_.first, yv = temp_c - origin_.second;
    hist_.emplace_back(x, yv);
    sums_[0] += 1;
    sums_[1] += x;
    sums_[2] += yv;
    sums_[3] += x * x;
    sums_[4] += x * yv;
    while (head_ < hist_.size() && hist_[head_].first < x - m_.rate_window_s) {
      const auto [ox, oy] = hist_[head_++];
      sums_[0] -= 1;
      sums_[1] -= ox;
      sums_[2] -= oy;
      sums_[3] -= ox * ox;
      sums_[4] -= ox * oy;
    }
    if (head_ > 4096 && head_ * 2 > hist_.size()) {
      hist_.erase(hist_.begin(), hist_.begin() + static_cast<std::ptrdiff_t>(head_));
      head_ = 0;
    }
    const double n = sums_[0];
    const double stt = sums_[3] - sums_[1] * sums_[1] / n, sty = sums_[4] - sums_[1] * sums_[2] / n;
    rate = n >= 2 && stt > 0 ? sty / stt : 0.0;
  }
  const double d = temp_c - m_.reference_c;
  for (auto [th, y] : {std::pair{&m_.gyro, y_gyro}, std::pair{&m_.accel, y_accel}}) {
    if (!*th || !y) continue;
    for (int i = 0; i < 3; ++i) {
      const ThermalAxis& a = (*th)->axes[static_cast<std::size_t>(i)];
      const double b = a.bias.Value(d, rate), k = a.scale_factor.Value(d);
      (*y)(i) = (((*y)(i) - b) * a.scale_factor.coefficients(0)) / k + a.bias.coefficients(0);
    }
  }
}

}  // namespace strapcal
