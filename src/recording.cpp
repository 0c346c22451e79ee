#include "strapcal/recording.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"

namespace strapcal {

// A view of (n, 3) doubles as Eigen::Vector3d needs their layouts to agree.
static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "Eigen::Vector3d is not 3 packed doubles");
static_assert(alignof(Eigen::Vector3d) <= alignof(double), "Eigen::Vector3d needs more than double alignment");

Recording ViewRecording(const double* t, const double* gyro, const double* accel, std::size_t n,
                        std::shared_ptr<const void> keep, std::string source) {
  Recording r;
  r.t = SampleColumn<double>::View(t, n, keep);
  r.gyro = SampleColumn<Eigen::Vector3d>::View(reinterpret_cast<const Eigen::Vector3d*>(gyro), n, keep);
  r.accel = SampleColumn<Eigen::Vector3d>::View(reinterpret_cast<const Eigen::Vector3d*>(accel), n, keep);
  r.source = std::move(source);
  return r;
}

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
