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
struct ImuModel;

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
  /// noise (bias instability) is included: sigma_eff of docs/theory.md §6.1.
  Eigen::Vector3d gyro_sem = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_sem = Eigen::Vector3d::Zero();
  /// Commanded attitude, body to ENU (C_b^n), when the procedure knows it.
  std::optional<Eigen::Matrix3d> c_b_n;
};

/// Flicker noise correlated over more than a dwell does not show in the
/// batch means of that dwell, yet moves its mean: each SEM then gets
/// (kFlickerFactor * 0.664 B) added in quadrature, B the bias instability
/// of the noise specification (docs/theory.md §6.1: sigma_eff^2 ~ N^2/T + (0.664 B)^2).
/// 1.38 is the ratio for a 300 s mean of strapcal's simulated flicker;
/// ideal 1/f noise gives 1.6-2.1 relative to the mean of 6-24 positions.
inline constexpr double kFlickerFactor = 1.38;

/// Averages each static position of a session over [start + trim, end - trim].
/// Throws Error when a window holds fewer than `min_samples` samples.
/// @param trim_s time dropped at each end of a window (s).
/// @param noise_spec when given, its `bias_instability` (unit) and
///   `scale_factor` (counts per unit) add the flicker floor above to each SEM.
std::vector<PositionMean> AveragePositions(const Recording& rec, const Session& session,
                                           double trim_s = 0.0, std::size_t min_samples = 20,
                                           const ImuModel* noise_spec = nullptr);

/// Mean, sample std and batch-means standard error of one window [i0, i1).
PositionMean AverageWindow(const Recording& rec, std::size_t i0, std::size_t i1,
                           std::size_t batches = 10);

}  // namespace strapcal
