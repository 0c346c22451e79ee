#pragma once
/// @file still_spans.hpp
/// Where a long record is still (strapcal allan): the static detector's
/// statistic (static_detector.hpp: the norm of the accelerometers' moving
/// variances over a centred window) against a multiple of its quiet level,
/// the 10th percentile over the record. Noise alone stays within about twice
/// the quiet level on any record length; handling, a turn or a tap rises far
/// above ten times it. The statistic is computed in blocks, so the memory
/// does not grow with the record.
#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace strapcal {

/// Options of StillSpans.
struct StillSpanOptions {
  int window_samples = 101;    ///< variance window (samples), odd, >= 11, as the static detector's
  double multiplier = 10;      ///< still: below this times the quiet level (1), > 1
  double trim_s = 0.25;        ///< dropped at each end of a still run (s), as the static detector's
  double min_duration_s = 1.0; ///< shortest still span kept, after trimming (s)
  std::string Validate() const;  ///< empty when valid
};

/// A still span: samples [i0, i1).
struct StillSpan {
  std::size_t i0 = 0, i1 = 0;
};

/// Still spans of uniformly sampled accelerometer channels (any one unit,
/// the same for all three), `rate_hz` (Hz), in time order. A record shorter
/// than the window has none. Throws UsageError for invalid options or
/// channels of different lengths.
std::vector<StillSpan> StillSpans(std::span<const double> ax, std::span<const double> ay, std::span<const double> az,
                                  double rate_hz, const StillSpanOptions& options = {});

}  // namespace strapcal
