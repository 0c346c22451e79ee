#include "strapcal/position_mean.hpp"

#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/session.hpp"

namespace strapcal {
namespace {

// Mean, sample std and batch-means standard error of one channel triad.
void Stats(const std::vector<Eigen::Vector3d>& x, std::size_t i0, std::size_t i1, std::size_t batches,
           Eigen::Vector3d* mean, Eigen::Vector3d* sd, Eigen::Vector3d* sem) {
  const std::size_t n = i1 - i0;
  // Two passes about a shifted origin for accuracy on large offsets (counts).
  const Eigen::Vector3d origin = x[i0];
  Eigen::Vector3d s = Eigen::Vector3d::Zero();
  for (std::size_t k = i0; k < i1; ++k) s += x[k] - origin;
  *mean = origin + s / static_cast<double>(n);
  Eigen::Vector3d ss = Eigen::Vector3d::Zero();
  for (std::size_t k = i0; k < i1; ++k) ss += (x[k] - *mean).cwiseAbs2();
  *sd = (ss / static_cast<double>(n > 1 ? n - 1 : 1)).cwiseSqrt();
  // Batch means: the scatter of the means of `batches` equal blocks sees
  // noise correlated over a block length, which sd/sqrt(n) would miss.
  const std::size_t b = std::min<std::size_t>(batches, n / 2);
  if (b < 2) {
    *sem = *sd / std::sqrt(static_cast<double>(n));
    return;
  }
  const std::size_t len = n / b;
  Eigen::Vector3d acc = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < b; ++j) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (std::size_t k = i0 + j * len; k < i0 + (j + 1) * len; ++k) m += x[k] - *mean;
    m /= static_cast<double>(len);
    acc += m.cwiseAbs2();
  }
  const Eigen::Vector3d batch_sem = (acc / static_cast<double>(b * (b - 1))).cwiseSqrt();
  // Never report less than the white-noise value.
  *sem = batch_sem.cwiseMax(*sd / std::sqrt(static_cast<double>(n)));
}

}  // namespace

PositionMean AverageWindow(const Recording& rec, std::size_t i0, std::size_t i1, std::size_t batches) {
  if (i1 <= i0 || i1 > rec.size()) throw Error("empty averaging window");
  PositionMean p;
  p.start_s = rec.t[i0];
  p.end_s = rec.t[i1 - 1];
  p.n_samples = i1 - i0;
  Stats(rec.gyro, i0, i1, batches, &p.gyro, &p.gyro_sd, &p.gyro_sem);
  Stats(rec.accel, i0, i1, batches, &p.accel, &p.accel_sd, &p.accel_sem);
  return p;
}

std::vector<PositionMean> AveragePositions(const Recording& rec, const Session& session, double trim_s,
                                           std::size_t min_samples, const ImuModel* spec) {
  std::vector<PositionMean> out;
  for (const auto& sp : session.positions) {
    const std::size_t i0 = rec.LowerIndex(sp.start_s + trim_s);
    const std::size_t i1 = rec.LowerIndex(sp.end_s - trim_s);
    if (i1 < i0 + min_samples)
      throw Error(fmt::format(
          "position \"{}\" ({} s to {} s) holds {} samples in the recording; need at least {} (is the recording "
          "shorter than the session?)",
          sp.label, sp.start_s, sp.end_s, i1 > i0 ? i1 - i0 : 0, min_samples));
    PositionMean p = AverageWindow(rec, i0, i1);
    p.label = sp.label;
    p.c_b_n = sp.c_b_n;
    if (spec) {
      const Eigen::Vector3d fg = kFlickerFactor * 0.664 * spec->gyro.bias_instability.cwiseProduct(spec->gyro.scale_factor.cwiseAbs());
      const Eigen::Vector3d fa = kFlickerFactor * 0.664 * spec->accel.bias_instability.cwiseProduct(spec->accel.scale_factor.cwiseAbs());
      p.gyro_sem = (p.gyro_sem.cwiseAbs2() + fg.cwiseAbs2()).cwiseSqrt();
      p.accel_sem = (p.accel_sem.cwiseAbs2() + fa.cwiseAbs2()).cwiseSqrt();
    }
    out.push_back(std::move(p));
  }
  return out;
}

}  // namespace strapcal
