#pragma once
/// @file recording.hpp
/// A recording: time-stamped raw outputs of both triads, in device units.
#include <Eigen/Core>
#include <string>
#include <vector>

namespace strapcal {

/// Samples in columns. `t` in s, `gyro` and `accel` in counts (or whatever
/// unit the source had: see the reader that filled it).
struct Recording {
  std::vector<double> t;               ///< time (s), strictly increasing
  std::vector<Eigen::Vector3d> gyro;   ///< gyro outputs (counts)
  std::vector<Eigen::Vector3d> accel;  ///< accelerometer outputs (counts)
  std::string source;                  ///< where it came from, for messages ("" when built in memory)
  std::size_t size() const { return t.size(); }
  /// Index of the first sample with t >= t_s (size() if none).
  std::size_t LowerIndex(double t_s) const;
};

/// What every user of a recording relies on, checked for one built in memory
/// (e.g. from arrays in Python): equal lengths, at least 2 samples, finite
/// values, time strictly increasing. Throws Error naming the first bad sample.
void CheckRecording(const Recording& rec);

}  // namespace strapcal
