#pragma once
/// @file position_mean.hpp
/// What calibration estimators consume: the averaged outputs of each static
/// position, with their noise.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace strapcal {

struct Recording;
struct Session;

/// One static dwell reduced to means.
struct PositionMean {
  std::string label;             ///< e.g. "ENU" or "p07"
  double start_s = 0, end_s = 0; ///< averaging window (s)
  std::size_t n_samples = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();    ///< mean gyro output (counts)
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();   ///< mean accel output (counts)
  Eigen::Vector3d gyro_sd = Eigen::Vector3d::Zero(); ///< sample std of one gyro sample (counts)
  Eigen::Vector3d accel_sd = Eigen::Vector3d::Zero();///< sample std of one accel sample (counts)
  /// Standard error of the mean (counts), by batch means so that coloured
  /// noise (bias instability) is included: sigma_eff of method.md §5.1.
  Eigen::Vector3d gyro_sem = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_sem = Eigen::Vector3d::Zero();
  /// Commanded attitude, body to ENU (C_b^n), when the procedure knows it.
  std::optional<Eigen::Matrix3d> c_b_n;
};

/// Averages each static position of a session over [start + trim, end - trim].
/// Throws Error when a window holds fewer than `min_samples` samples.
/// @param trim_s time dropped at each end of a window (s).
std::vector<PositionMean> AveragePositions(const Recording& rec, const Session& session,
                                           double trim_s = 0.0, std::size_t min_samples = 20);

/// Mean, sample std and batch-means standard error of one window [i0, i1).
PositionMean AverageWindow(const Recording& rec, std::size_t i0, std::size_t i1,
                           std::size_t batches = 10);

}  // namespace strapcal
