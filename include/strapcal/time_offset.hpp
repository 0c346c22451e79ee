#pragma once
/// @file time_offset.hpp
/// The accelerometer-gyro time offset (docs/rotation_integration.md#time-offset):
/// rotation integration estimates by how much the gyro channel lags the
/// accelerometer channel, with its 1σ. When that is significant (|δ| > 2.576 σ,
/// 1 % two-sided), the calibration refits on the gyro channel advanced by δ,
/// the file carries δ and its σ (`gyro.time_offset_s`, `gyro.time_offset_sd_s`),
/// and `apply` advances the gyro channel by δ before calibrating each sample:
/// a gyro sample at t is the rate at t − δ, so the rate at t is the gyro
/// channel interpolated (linearly) at t + δ. At the ends of the record the
/// nearest sample is used. A non-significant δ is reported and not applied: a
/// shift by an estimate indistinguishable from 0 adds its own error.
#include <deque>
#include <optional>

#include "strapcal/calibration_result.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/recording.hpp"

namespace strapcal {

/// The z of a significant offset: 2.576 (two-sided 1 %).
inline constexpr double kTimeOffsetSignificance = 2.576;

/// The offset (s) to apply: the triad's time_offset_s when it and its σ are
/// finite and |δ| > kTimeOffsetSignificance σ, else nullopt.
std::optional<double> SignificantTimeOffset(const TriadCalibration& gyro);

/// Streams samples with the gyro channel advanced by `offset_s` (> 0: the
/// gyro lags), holding as few samples as the offset needs. Times must increase.
class GyroAligner {
 public:
  explicit GyroAligner(double offset_s) : offset_(offset_s) {}
  void Push(const Sample& s);
  /// No more samples will be pushed: the last ones can be popped.
  void Finish() { finished_ = true; }
  /// The next sample, its gyro interpolated at t + offset; false when it
  /// needs samples not yet pushed (or none is left).
  bool Pop(Sample* out);

 private:
  double offset_;
  bool finished_ = false;
  std::deque<Sample> buf_;   // samples from base_ on
  std::size_t base_ = 0;     // absolute index of buf_.front()
  std::size_t next_ = 0;     // absolute index of the next sample to pop
  std::size_t pushed_ = 0;
};

/// The recording with its gyro channel advanced by `offset_s` (GyroAligner).
Recording AlignGyro(const Recording& rec, double offset_s);

}  // namespace strapcal
