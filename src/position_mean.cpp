#include "strapcal/position_mean.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/session.hpp"
#include "strapcal/statistics.hpp"

namespace strapcal {
namespace {

// Mean, sample std and batch-means standard error of each axis of a triad.
void Stats(const SampleColumn<Eigen::Vector3d>& x, std::size_t i0, std::size_t i1, std::size_t batches,
           Eigen::Vector3d* mean, Eigen::Vector3d* sd, Eigen::Vector3d* sem) {
  std::vector<double> axis(i1 - i0);
  for (int a = 0; a < 3; ++a) {
    for (std::size_t k = i0; k < i1; ++k) axis[k - i0] = x[k](a);
    const SeriesStats s = BatchMeans(axis, batches);
    (*mean)(a) = s.mean;
    (*sd)(a) = s.sd;
    (*sem)(a) = s.sem;
  }
}

}  // namespace

Eigen::Vector3d FlickerFloor(const TriadModel& spec) {
  return kFlickerFactor * kBiasInstabilityAdev * spec.bias_instability.cwiseProduct(spec.scale_factor.cwiseAbs());
}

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

std::vector<StaticInterval> AverageSessionWindows(const Recording& rec, const Session& session, double trim_s,
                                                  std::size_t min_samples, const ImuModel* spec) {
  std::vector<StaticInterval> out;
  for (const auto& sp : session.positions) {
    const auto [start_s, end_s] = WindowTimes(rec, sp);
    const std::size_t i0 = rec.LowerIndex(start_s + trim_s);
    const std::size_t i1 = rec.LowerIndex(end_s - trim_s);
    if (end_s - start_s <= 2 * trim_s)
      throw Error(fmt::format("position \"{}\" lasts {} s, no more than twice --trim ({} s dropped at each end); give a "
                              "smaller --trim",
                              sp.label, end_s - start_s, trim_s));
    if (i1 < i0 + min_samples)
      throw Error(fmt::format(
          "position \"{}\" ({} s to {} s) holds {} samples in the recording; need at least {} (is the recording "
          "shorter than the session?)",
          sp.label, start_s, end_s, i1 > i0 ? i1 - i0 : 0, min_samples));
    StaticInterval iv;
    iv.i0 = i0;
    iv.i1 = i1;
    iv.mean = AverageWindow(rec, i0, i1);
    iv.mean.label = sp.label;
    iv.mean.c_b_n = sp.c_b_n;
    out.push_back(std::move(iv));
  }
  if (spec) AddFlickerFloor(&out, *spec);
  return out;
}

void AddFlickerFloor(std::vector<StaticInterval>* intervals, const ImuModel& spec) {
  const Eigen::Vector3d fg = FlickerFloor(spec.gyro), fa = FlickerFloor(spec.accel);
  for (StaticInterval& iv : *intervals) {
    iv.mean.gyro_sem = (iv.mean.gyro_sem.cwiseAbs2() + fg.cwiseAbs2()).cwiseSqrt();
    iv.mean.accel_sem = (iv.mean.accel_sem.cwiseAbs2() + fa.cwiseAbs2()).cwiseSqrt();
  }
}

std::vector<PositionMean> AveragePositions(const Recording& rec, const Session& session, double trim_s,
                                           std::size_t min_samples, const ImuModel* spec) {
  std::vector<PositionMean> out;
  for (StaticInterval& iv : AverageSessionWindows(rec, session, trim_s, min_samples, spec))
    out.push_back(std::move(iv.mean));
  return out;
}

void CheckInputMagnitude(const std::string& method, Sensor sensor, const std::vector<PositionMean>& positions,
                         double R, const TriadModel& prior) {
  if (positions.empty()) return;
  const bool gyro = sensor == Sensor::kGyro;
  double lo = 1e300, hi = 0, sum = 0;
  for (const PositionMean& p : positions) {
    const double r = prior.Input(gyro ? p.gyro : p.accel).norm() / R;
    lo = std::min(lo, r);
    hi = std::max(hi, r);
    sum += r;
  }
  const double mean = sum / static_cast<double>(positions.size());
  // Wrong units (or a prior for another unit): a factor 2 leaves room for any
  // factory prior; a column in mg or in the wrong counts is far outside it.
  if (!gyro && !(mean > 0.5 && mean < 2))
    throw Error(fmt::format("accel: with the prior's scale factors and biases the static positions read |a| = {:.6g} "
                            "m/s^2 on average, {:.3g} times g = {:.6g} m/s^2; the accelerometer columns are in other "
                            "units than the prior's counts, or the prior (--prior, or the session's nominal values) is "
                            "wrong",
                            mean * R, mean, R));
  // A prior (or a sensor) that does not see the reference at all: say so plainly
  // rather than as a singular design (e.g. a MEMS gyro whose bias is 100 Omega).
  if (hi > 3.0 || lo < 1.0 / 3.0)
    throw Error(fmt::format(
        "{}: with the prior, the {} position norms are {:.3g} to {:.3g} times the reference {:.6g} {} (expected near 1): "
        "the prior's bias or scale factor is far off, or the {} cannot sense {} (MEMS gyros and Earth rate: "
        "docs/theory.md §6.5); give a better --prior{}",
        method, ToString(sensor), lo, hi, R, InputUnit(sensor), ToString(sensor), gyro ? "Earth rate" : "gravity",
        gyro ? ", or calibrate the gyros by rotation: --gyro-method rotation-integration (poses turned by hand) or "
               "--method rate (a rate table)"
             : ""));
}

}  // namespace strapcal
