#include "strapcal/sigma_target.hpp"

#include <fast_float/fast_float.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

namespace {
constexpr SigmaTerm kTerms[] = {SigmaTerm::kAccelScale, SigmaTerm::kAccelBias,  SigmaTerm::kAccelMisalignment,
                                SigmaTerm::kGyroScale,  SigmaTerm::kGyroBias,   SigmaTerm::kGyroMisalignment};

bool IsGyro(SigmaTerm t) {
  return t == SigmaTerm::kGyroScale || t == SigmaTerm::kGyroBias || t == SigmaTerm::kGyroMisalignment;
}

std::string TermList() {
  std::string s;
  for (SigmaTerm t : kTerms) s += (s.empty() ? "" : ", ") + std::string(ToString(t));
  return s;
}

std::string Figure(double x) { return fmt::format("{:.3g}", x); }
}  // namespace

const char* ToString(SigmaTerm t) {
  switch (t) {
    case SigmaTerm::kAccelScale: return "accel_scale_ppm";
    case SigmaTerm::kAccelBias: return "accel_bias_ug";
    case SigmaTerm::kAccelMisalignment: return "accel_misalignment_arcsec";
    case SigmaTerm::kGyroScale: return "gyro_scale_ppm";
    case SigmaTerm::kGyroBias: return "gyro_bias_degph";
    case SigmaTerm::kGyroMisalignment: return "gyro_misalignment_arcsec";
  }
  return "?";
}

const char* Describe(SigmaTerm t) {
  switch (t) {
    case SigmaTerm::kAccelScale: return "accelerometer scale factor";
    case SigmaTerm::kAccelBias: return "accelerometer bias";
    case SigmaTerm::kAccelMisalignment: return "accelerometer misalignment";
    case SigmaTerm::kGyroScale: return "gyro scale factor";
    case SigmaTerm::kGyroBias: return "gyro bias";
    case SigmaTerm::kGyroMisalignment: return "gyro misalignment";
  }
  return "?";
}

const char* UnitOf(SigmaTerm t) {
  switch (t) {
    case SigmaTerm::kAccelScale:
    case SigmaTerm::kGyroScale: return "ppm";
    case SigmaTerm::kAccelBias: return "ug";
    case SigmaTerm::kGyroBias: return "deg/h";
    case SigmaTerm::kAccelMisalignment:
    case SigmaTerm::kGyroMisalignment: return "arcsec";
  }
  return "?";
}

std::vector<SigmaTerm> AllSigmaTerms() { return {std::begin(kTerms), std::end(kTerms)}; }

SigmaTarget ParseSigmaTarget(const std::string& text) {
  const auto eq = text.find('=');
  const std::string name = text.substr(0, eq);
  const auto it = std::find_if(std::begin(kTerms), std::end(kTerms), [&](SigmaTerm t) { return name == ToString(t); });
  if (eq == std::string::npos || it == std::end(kTerms))
    throw UsageError(fmt::format("--max-sigma {}: expected TERM=VALUE, TERM one of {} (the unit is in the name)", text,
                                 TermList()));
  const std::string v = text.substr(eq + 1);
  double x = 0;
  const auto r = fast_float::from_chars(v.data(), v.data() + v.size(), x);
  if (v.empty() || r.ec != std::errc() || r.ptr != v.data() + v.size() || !std::isfinite(x) || !(x > 0))
    throw UsageError(fmt::format("--max-sigma {}: the value \"{}\" is not a number > 0 ({})", text, v, UnitOf(*it)));
  return {*it, x, true};
}

SigmaTarget DefaultSigmaTarget(SigmaTerm t) {
  switch (t) {
    case SigmaTerm::kAccelScale:
    case SigmaTerm::kGyroScale: return {t, 30000, false};
    case SigmaTerm::kAccelMisalignment:
    case SigmaTerm::kGyroMisalignment: return {t, 7200, false};
    case SigmaTerm::kAccelBias: return {t, 100000, false};
    case SigmaTerm::kGyroBias: return {t, 36000, false};
  }
  return {t, 0, false};
}

std::vector<SigmaTarget> SigmaTargets(const std::vector<SigmaTarget>& given) {
  std::vector<SigmaTarget> out;
  for (SigmaTerm t : kTerms) {
    const auto it = std::find_if(given.begin(), given.end(), [&](const SigmaTarget& g) { return g.term == t; });
    out.push_back(it != given.end() ? *it : DefaultSigmaTarget(t));
  }
  return out;
}

std::string ValidateSigmaTargets(const std::vector<SigmaTarget>& given) {
  for (std::size_t i = 0; i < given.size(); ++i) {
    if (!(given[i].value > 0) || !std::isfinite(given[i].value))
      return fmt::format("invalid option: max_sigma {} = {} ({}); expected > 0", ToString(given[i].term),
                         given[i].value, UnitOf(given[i].term));
    for (std::size_t j = 0; j < i; ++j)
      if (given[j].term == given[i].term) return fmt::format("--max-sigma {} given twice", ToString(given[i].term));
  }
  return {};
}

std::optional<TermSigma> SigmaOf(const TriadCalibration& c, SigmaTerm t) {
  if (IsGyro(t) != (c.sensor == Sensor::kGyro)) return std::nullopt;
  TermSigma out;
  out.sigma = -1;
  auto take = [&](double v, int axis) {
    if (std::isfinite(v) && v > out.sigma) out = {v, axis};
  };
  const double bias_unit = c.sensor == Sensor::kGyro ? units::kDegPerHour : units::kMicroG;
  for (int i = 0; i < 3; ++i) {
    const double k = std::abs(c.scale_factor(i));
    if (!(k > 0)) continue;
    if (t == SigmaTerm::kAccelScale || t == SigmaTerm::kGyroScale) take(c.scale_factor_sd(i) / k / units::kPpm, i);
    if (t == SigmaTerm::kAccelBias || t == SigmaTerm::kGyroBias) take(c.bias_sd(i) / k / bias_unit, i);
  }
  if ((t == SigmaTerm::kAccelMisalignment || t == SigmaTerm::kGyroMisalignment) && c.misalignment_sd)
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (i != j) take((*c.misalignment_sd)(i, j) / units::kArcsec, 3 * i + j);
  if (!(out.sigma > 0)) return std::nullopt;  // not estimated (fixed terms have no sigma)
  return out;
}

std::optional<SigmaShortfall> FirstShortfall(const TriadCalibration* gyro, const TriadCalibration* accel,
                                             const std::vector<SigmaTarget>& targets, bool gyro_by_turns) {
  for (const SigmaTarget& t : targets) {
    const TriadCalibration* c = IsGyro(t.term) ? gyro : accel;
    if (!c) continue;
    const std::optional<TermSigma> s = SigmaOf(*c, t.term);
    if (!s || s->sigma <= t.value) continue;
    SigmaShortfall f;
    f.target = t;
    f.reached = *s;
    f.from_turns = gyro_by_turns && (t.term == SigmaTerm::kGyroScale || t.term == SigmaTerm::kGyroMisalignment);
    return f;
  }
  return std::nullopt;
}

void ExplainShortfall(SigmaShortfall* s, const std::vector<RestVariance>& rests) {
  const SigmaTarget& t = s->target;
  const char* unit = UnitOf(t.term);
  const std::string axis = t.term == SigmaTerm::kAccelMisalignment || t.term == SigmaTerm::kGyroMisalignment
                               ? fmt::format("entry {}{}", "xyz"[s->reached.axis / 3], "xyz"[s->reached.axis % 3])
                               : fmt::format("axis {}", "xyz"[s->reached.axis]);
  const std::string asked =
      t.given ? fmt::format("the --max-sigma {}={} asked", ToString(t.term), Figure(t.value))
              : fmt::format("the default target {} {} (the widest factory tolerance: a calibration knowing it worse "
                            "than a datasheet; --max-sigma {}=VALUE sets another)",
                            Figure(t.value), unit, ToString(t.term));
  const std::string head = fmt::format("the calibration misses its sigma target: {} 1-sigma {} {} ({}) against {}",
                                       Describe(t.term), Figure(s->reached.sigma), unit, axis, asked);
  if (s->from_turns) {
    s->needed_dwell_s = 0;
    s->message = head +
                 "\nthe turns determine it, not the rests: record more whole turns about each axis (its sigma falls "
                 "about as 1/sqrt of their number), or turn more slowly and evenly";
    return;
  }
  double total = 0, white = 0, inv_t = 0;
  for (const auto& r : rests) {
    total += r.total;
    white += r.white;
    inv_t += 1.0 / std::max(r.end_s - r.start_s, 1e-9);
  }
  s->white_fraction = total > 0 && white > 0 ? std::clamp(white / total, 0.0, 1.0) : 1.0;
  const double f = s->white_fraction, r2 = std::pow(t.value / s->reached.sigma, 2);  // target²/σ² < 1
  const double alpha = (r2 - (1 - f)) / f;  // the factor Σ 1/T must fall by
  const std::string model =
      fmt::format("{:.0f} % of the rests' noise is white, which falls as 1/sqrt(dwell); the rest (bias instability, "
                  "random walk) does not", 100 * f);
  if (!(alpha > 0) || rests.empty()) {
    s->needed_dwell_s = std::numeric_limits<double>::infinity();
    s->message = head + fmt::format("\nno dwell reaches it: {}, and alone it gives {} {}; record more rests (repeat the "
                                    "procedure: the sigma falls about as 1/sqrt of the number of rests)",
                                    model, Figure(s->reached.sigma * std::sqrt(1 - f)), unit);
    return;
  }
  // Σ 1/max(T_p, D) = α Σ 1/T_p: decreasing in D, solved by bisection.
  auto sum_at = [&](double d) {
    double x = 0;
    for (const auto& r : rests) x += 1.0 / std::max(r.end_s - r.start_s, d);
    return x;
  };
  double lo = 0, hi = 1;
  while (sum_at(hi) > alpha * inv_t) hi *= 2;
  for (int i = 0; i < 100; ++i) {
    const double mid = 0.5 * (lo + hi);
    (sum_at(mid) > alpha * inv_t ? lo : hi) = mid;
  }
  s->needed_dwell_s = hi;
  s->short_rests.clear();
  std::string list;
  for (std::size_t p = 0; p < rests.size(); ++p) {
    const double d = rests[p].end_s - rests[p].start_s;
    if (d >= hi) continue;
    s->short_rests.push_back(p);
    list += fmt::format("\n  rest {} ({}{:.1f}-{:.1f} s): {:.1f} s", p + 1,
                        rests[p].label.empty() ? "" : rests[p].label + ", ", rests[p].start_s, rests[p].end_s, d);
  }
  s->message = head + fmt::format("\nthe rests are too short for their noise: {} of {} are shorter than the {:.1f} s "
                                  "each needs ({}):{}\nrecord each rest for at least {:.1f} s",
                                  s->short_rests.size(), rests.size(), hi, model, list, std::ceil(hi * 10) / 10);
}

}  // namespace strapcal
