#include "strapcal/recording.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"

namespace strapcal {

std::size_t Recording::LowerIndex(double t_s) const {
  return static_cast<std::size_t>(std::lower_bound(t.begin(), t.end(), t_s) - t.begin());
}

void CheckRecording(const Recording& rec) {
  const std::string name = rec.source.empty() ? "recording" : rec.source;
  if (rec.gyro.size() != rec.t.size() || rec.accel.size() != rec.t.size())
    throw Error(fmt::format("{}: {} times, {} gyro and {} accelerometer samples; expected as many of each", name,
                            rec.t.size(), rec.gyro.size(), rec.accel.size()));
  if (rec.t.size() < 2) throw Error(fmt::format("{}: {} samples; need at least 2", name, rec.t.size()));
  for (std::size_t i = 0; i < rec.t.size(); ++i) {
    if (!std::isfinite(rec.t[i]) || !rec.gyro[i].allFinite() || !rec.accel[i].allFinite())
      throw Error(fmt::format("{}: sample {} (t = {} s) is not finite", name, i, rec.t[i]));
    if (i > 0 && !(rec.t[i] > rec.t[i - 1]))
      throw Error(fmt::format("{}: sample {}: time {} s does not increase (previous sample at {} s)", name, i, rec.t[i],
                              rec.t[i - 1]));
  }
}

}  // namespace strapcal
