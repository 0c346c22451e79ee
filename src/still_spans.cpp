#include "strapcal/still_spans.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/static_detector.hpp"

namespace strapcal {

std::string StillSpanOptions::Validate() const {
  if (window_samples < 11 || window_samples % 2 == 0)
    return fmt::format("invalid option: window_samples = {}; expected an odd number >= 11", window_samples);
  if (!(multiplier > 1) || !std::isfinite(multiplier))
    return fmt::format("invalid option: multiplier = {} (1); expected > 1", multiplier);
  if (!(trim_s >= 0) || !std::isfinite(trim_s)) return fmt::format("invalid option: trim_s = {} (s); expected >= 0", trim_s);
  if (!(min_duration_s >= 0) || !std::isfinite(min_duration_s))
    return fmt::format("invalid option: min_duration_s = {} (s); expected >= 0", min_duration_s);
  return {};
}

namespace {

// The static detector's statistic for centres [c0, c1), from a block with the window's margins.
void Statistic(std::span<const double> ax, std::span<const double> ay, std::span<const double> az, std::size_t c0,
               std::size_t c1, int window, std::vector<double>* out) {
  const std::size_t h = static_cast<std::size_t>(window / 2);
  const std::size_t a = c0 - h, b = c1 + h;  // c0 >= h and c1 + h <= n by the caller
  std::vector<Eigen::Vector3d> x(b - a);
  for (std::size_t i = a; i < b; ++i) x[i - a] = Eigen::Vector3d(ax[i], ay[i], az[i]);
  const std::vector<double> s = MovingVarianceNorm(x, window);
  out->assign(s.begin() + static_cast<long>(h), s.end() - static_cast<long>(h));
}

}  // namespace

std::vector<StillSpan> StillSpans(std::span<const double> ax, std::span<const double> ay, std::span<const double> az,
                                  double rate_hz, const StillSpanOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (ay.size() != ax.size() || az.size() != ax.size())
    throw UsageError(fmt::format("still spans: accelerometer channels of {}, {} and {} samples; expected equal lengths",
                                 ax.size(), ay.size(), az.size()));
  if (!(rate_hz > 0)) throw UsageError(fmt::format("still spans: rate {} Hz; expected > 0", rate_hz));
  const std::size_t n = ax.size(), w = static_cast<std::size_t>(o.window_samples), h = w / 2;
  if (n < w) return {};
  const std::size_t first = h, last = n - h;  // window centres [first, last)
  constexpr std::size_t kBlock = std::size_t{1} << 18;
  // Pass 1: the quiet level, the 10th percentile of the statistic (every 8th centre).
  std::vector<double> sample, s;
  for (std::size_t c = first; c < last; c += kBlock) {
    Statistic(ax, ay, az, c, std::min(last, c + kBlock), o.window_samples, &s);
    for (std::size_t i = 0; i < s.size(); i += 8)
      if (std::isfinite(s[i])) sample.push_back(s[i]);
  }
  if (sample.empty()) return {};
  std::nth_element(sample.begin(), sample.begin() + static_cast<long>(sample.size() / 10), sample.end());
  const double threshold = o.multiplier * sample[sample.size() / 10];
  // Pass 2: runs of centres below it, trimmed.
  std::vector<StillSpan> out;
  const std::size_t trim = static_cast<std::size_t>(std::llround(o.trim_s * rate_hz));
  const double min_samples = o.min_duration_s * rate_hz;
  std::size_t run0 = 0;
  bool in = false;
  auto close = [&](std::size_t end) {
    if (end <= run0 + 2 * trim) return;
    const StillSpan sp{run0 + trim, end - trim};
    if (static_cast<double>(sp.i1 - sp.i0) >= min_samples && sp.i1 > sp.i0) out.push_back(sp);
  };
  for (std::size_t c = first; c < last; c += kBlock) {
    Statistic(ax, ay, az, c, std::min(last, c + kBlock), o.window_samples, &s);
    for (std::size_t i = 0; i < s.size(); ++i) {
      const bool still = s[i] < threshold;  // NaN: not still
      if (still && !in) run0 = c + i, in = true;
      if (!still && in) close(c + i), in = false;
    }
  }
  if (in) close(last);
  return out;
}

}  // namespace strapcal
