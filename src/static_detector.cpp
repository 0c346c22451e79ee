#include "strapcal/static_detector.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "strapcal/error.hpp"
#include "strapcal/norm_calibration.hpp"

namespace strapcal {

std::string StaticDetectorOptions::Validate() const {
  if (!(init_s > 0)) return fmt::format("invalid option: init_s = {} (s); expected > 0", init_s);
  if (window_samples < 11 || window_samples % 2 == 0)
    return fmt::format("invalid option: window_samples = {}; expected odd and >= 11", window_samples);
  if (multipliers.empty()) return "invalid option: multipliers is empty; expected at least one (e.g. 2..10)";
  for (double k : multipliers)
    if (!(k > 0) || !std::isfinite(k)) return fmt::format("invalid option: multiplier = {} (1); expected > 0", k);
  if (!(min_duration_s >= 0)) return fmt::format("invalid option: min_duration_s = {} (s); expected >= 0", min_duration_s);
  if (!(trim_s >= 0)) return fmt::format("invalid option: trim_s = {} (s); expected >= 0", trim_s);
  if (min_intervals < 2) return fmt::format("invalid option: min_intervals = {}; expected >= 2", min_intervals);
  if (!(reference > 0)) return fmt::format("invalid option: reference = {}; expected > 0", reference);
  return {};
}

std::string StaticDetection::BriefReport() const {
  return fmt::format("{} static intervals (multiplier {:g}, threshold {:.4g}, chi2/dof {:.3g}; base level {:.4g})",
                     intervals.size(), multiplier, threshold,
                     accel_fit.dof > 0 ? accel_fit.chi2 / accel_fit.dof : 0.0, init_variance);
}

std::vector<double> MovingVarianceNorm(const std::vector<Eigen::Vector3d>& x, int window_samples) {
  const std::size_t n = x.size();
  const std::size_t h = static_cast<std::size_t>(window_samples / 2);
  std::vector<double> s(n, std::numeric_limits<double>::infinity());
  if (n < static_cast<std::size_t>(window_samples)) return s;
  const Eigen::Vector3d o = x[0];  // origin against cancellation on large offsets (counts)
  Eigen::Vector3d s1 = Eigen::Vector3d::Zero(), s2 = Eigen::Vector3d::Zero();
  const double w = static_cast<double>(window_samples);
  for (std::size_t k = 0; k < static_cast<std::size_t>(window_samples); ++k) {
    const Eigen::Vector3d d = x[k] - o;
    s1 += d;
    s2 += d.cwiseAbs2();
  }
  for (std::size_t i = h;; ++i) {
    const Eigen::Vector3d var = ((s2 - s1.cwiseAbs2() / w) / (w - 1)).cwiseMax(0.0);
    s[i] = var.norm();
    if (i + h + 1 >= n) break;
    const Eigen::Vector3d in = x[i + h + 1] - o, out = x[i - h] - o;
    s1 += in - out;
    s2 += in.cwiseAbs2() - out.cwiseAbs2();
    if ((i & 4095) == 0) {  // re-sum now and then: no drift of the running sums
      s1.setZero();
      s2.setZero();
      for (std::size_t k = i + 1 - h; k <= i + h + 1; ++k) {
        const Eigen::Vector3d d = x[k] - o;
        s1 += d;
        s2 += d.cwiseAbs2();
      }
    }
  }
  return s;
}

std::vector<StaticInterval> IntervalsBelow(const Recording& rec, const std::vector<double>& s, double threshold,
                                           const StaticDetectorOptions& o) {
  std::vector<StaticInterval> out;
  const std::size_t n = s.size();
  std::size_t i = 0;
  while (i < n) {
    if (!(s[i] < threshold)) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < n && s[j] < threshold) ++j;
    // Run of static window centres [i, j); trim.
    const std::size_t a = rec.LowerIndex(rec.t[i] + o.trim_s);
    std::size_t b = j;
    while (b > a && rec.t[b - 1] > rec.t[j - 1] - o.trim_s) --b;
    if (b > a + 1 && rec.t[b - 1] - rec.t[a] >= o.min_duration_s) {
      StaticInterval iv;
      iv.i0 = a;
      iv.i1 = b;
      out.push_back(iv);
    }
    i = j;
  }
  for (std::size_t k = 0; k < out.size(); ++k) {
    out[k].mean = AverageWindow(rec, out[k].i0, out[k].i1);
    out[k].mean.label = fmt::format("s{:02d}", k + 1);
  }
  return out;
}

TriadModel EllipsoidPrior(Sensor sensor, const std::vector<PositionMean>& positions, double reference) {
  const int p = static_cast<int>(positions.size());
  if (p < 6)
    throw Error(fmt::format("{} ellipsoid start: {} positions; need at least 6 in different attitudes",
                            ToString(sensor), p));
  auto y = [&](int k) -> const Eigen::Vector3d& {
    return sensor == Sensor::kGyro ? positions[k].gyro : positions[k].accel;
  };
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (int k = 0; k < p; ++k) m += y(k);
  m /= p;
  Eigen::Vector3d sd = Eigen::Vector3d::Zero();
  for (int k = 0; k < p; ++k) sd += (y(k) - m).cwiseAbs2();
  sd = (sd / p).cwiseSqrt();
  for (int i = 0; i < 3; ++i)
    if (!(sd(i) > 0) || !std::isfinite(sd(i)))
      throw Error(fmt::format("{} ellipsoid start: axis {} does not change between positions; the poses must "
                              "point every axis up and down", ToString(sensor), "xyz"[i]));
  Eigen::MatrixXd A(p, 6);
  for (int k = 0; k < p; ++k) {
    const Eigen::Vector3d z = (y(k) - m).cwiseQuotient(sd);
    A.row(k) << z(0) * z(0), z(1) * z(1), z(2) * z(2), z(0), z(1), z(2);
  }
  const Eigen::VectorXd q = A.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(p));
  TriadModel t;
  double s = 1;
  Eigen::Vector3d c;
  for (int i = 0; i < 3; ++i) {
    if (!(q(i) > 0))
      throw Error(fmt::format("{} ellipsoid start: the position means do not lie on an ellipsoid (axis {}); need "
                              "positions spread over all directions", ToString(sensor), "xyz"[i]));
    c(i) = -q(3 + i) / (2 * q(i));
    s += q(i) * c(i) * c(i);
  }
  for (int i = 0; i < 3; ++i) {
    t.bias(i) = m(i) + sd(i) * c(i);
    t.scale_factor(i) = sd(i) * std::sqrt(s / q(i)) / reference;
  }
  return t;
}

StaticDetection DetectStatic(const Recording& rec, const StaticDetectorOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  const std::size_t n = rec.size();
  if (n < static_cast<std::size_t>(o.window_samples) || rec.t.back() - rec.t.front() <= o.init_s)
    throw Error(fmt::format("recording too short: {} samples over {:.3g} s; need more than the initial rest period "
                            "of {} s (option init) and a window of {} samples",
                            n, n ? rec.t.back() - rec.t.front() : 0.0, o.init_s, o.window_samples));
  const std::size_t i_init = rec.LowerIndex(rec.t.front() + o.init_s);
  if (i_init < static_cast<std::size_t>(o.window_samples))
    throw Error(fmt::format("the initial rest period of {} s holds {} samples; need at least the window ({})", o.init_s,
                            i_init, o.window_samples));
  // Base level: variance norm over the initial rest period.
  StaticDetection d;
  {
    const PositionMean m0 = AverageWindow(rec, 0, i_init);
    d.init_variance = m0.accel_sd.cwiseAbs2().norm();
  }
  if (!std::isfinite(d.init_variance))
    throw Error("the accelerometer variance over the initial rest period is not finite (NaN or Inf in the data)");
  if (!(d.init_variance > 0))
    throw Error(fmt::format("the accelerometer outputs do not vary at all over the initial {} s; a variance threshold "
                            "cannot be set (quantized or synthetic data without noise?)", o.init_s));
  const std::vector<double> s = MovingVarianceNorm(rec.accel, o.window_samples);

  double best = std::numeric_limits<double>::infinity();
  std::size_t most = 0;
  for (double k : o.multipliers) {
    ThresholdCandidate c;
    c.multiplier = k;
    c.threshold = k * d.init_variance;
    c.chi2_per_dof = std::numeric_limits<double>::infinity();
    std::vector<StaticInterval> iv = IntervalsBelow(rec, s, c.threshold, o);
    c.intervals = iv.size();
    most = std::max(most, iv.size());
    if (iv.size() < o.min_intervals) {
      c.note = fmt::format("{} intervals < {} (min_intervals)", iv.size(), o.min_intervals);
      d.candidates.push_back(c);
      continue;
    }
    std::vector<PositionMean> means;
    for (const auto& x : iv) means.push_back(x.mean);
    try {
      NormOptions no;
      no.model = NormModel::kM9;
      const TriadModel prior = EllipsoidPrior(Sensor::kAccel, means, o.reference);
      TriadCalibration fit = NormLM(Sensor::kAccel, means, o.reference, prior, no);
      c.chi2_per_dof = fit.dof > 0 ? fit.chi2 / fit.dof : std::numeric_limits<double>::infinity();
      c.usable = std::isfinite(c.chi2_per_dof);
      if (!c.usable) c.note = "no degrees of freedom left";
      if (c.usable && c.chi2_per_dof < best) {
        best = c.chi2_per_dof;
        d.multiplier = k;
        d.threshold = c.threshold;
        d.intervals = std::move(iv);
        d.accel_fit = std::move(fit);
      }
    } catch (const Error& e) {
      c.note = e.what();
    }
    d.candidates.push_back(c);
  }
  if (!std::isfinite(best)) {
    std::string why;
    for (const auto& c : d.candidates)
      why += fmt::format("{}  k={:g}: {}", why.empty() ? "" : ";", c.multiplier, c.note);
    throw Error(fmt::format("static detection failed: at most {} static intervals found at any threshold, and no "
                            "threshold gave {} intervals with a usable norm fit ({}); record more poses (at least {}, "
                            "every axis up and down) with rests of a few seconds",
                            most, o.min_intervals, why, o.min_intervals));
  }
  return d;
}

}  // namespace strapcal
