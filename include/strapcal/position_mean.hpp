#pragma once
/// @file position_mean.hpp
/// What calibration estimators consume: the averaged outputs of each static
/// position (a session's window or a detected rest), with their noise, and the
/// check that the means read the reference magnitude with a given prior.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/sensor_model.hpp"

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
  /// noise (bias instability) is included: sigma_eff of docs/theory.md §6.1.
  Eigen::Vector3d gyro_sem = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_sem = Eigen::Vector3d::Zero();
  /// Commanded attitude, body to ENU (C_b^n), when the procedure knows it.
  std::optional<Eigen::Matrix3d> c_b_n;
};

/// A window of samples [i0, i1) of a recording with its means: a static
/// position of a session, or an interval found by static detection.
struct StaticInterval {
  std::size_t i0 = 0, i1 = 0;
  PositionMean mean;               ///< means, sd and SEM over [i0, i1)
  double duration_s() const { return mean.end_s - mean.start_s; }
};

/// Flicker noise correlated over more than a dwell does not show in the
/// batch means of that dwell, yet moves its mean: each SEM then gets
/// (kFlickerFactor * 0.664 B) added in quadrature, B the bias instability
/// of the noise specification (docs/theory.md §6.1: sigma_eff^2 ~ N^2/T + (0.664 B)^2).
/// 1.38 is the ratio for a 300 s mean of strapcal's simulated flicker;
/// ideal 1/f noise gives 1.6-2.1 relative to the mean of 6-24 positions.
/// FlickerFloor() is that floor, the one formula for it.
inline constexpr double kFlickerFactor = 1.38;

/// The flicker floor of one mean of a triad with noise specification `spec`:
/// kFlickerFactor · kBiasInstabilityAdev · B ∘ |K| (counts), B its
/// bias_instability (unit) and K its scale_factor (counts per unit).
Eigen::Vector3d FlickerFloor(const TriadModel& spec);

/// Adds the flicker floor of `spec` (FlickerFloor of each triad) in quadrature
/// to the SEMs of every interval.
void AddFlickerFloor(std::vector<StaticInterval>* intervals, const ImuModel& spec);

/// Mean, sample std and batch-means standard error of one window [i0, i1).
PositionMean AverageWindow(const Recording& rec, std::size_t i0, std::size_t i1,
                           std::size_t batches = 10);

/// Averages each static position of a session over [start + trim, end - trim]
/// (sample windows of the session are taken as the times of their samples).
/// Throws Error when a window holds fewer than `min_samples` samples.
/// @param trim_s time dropped at each end of a window (s).
/// @param noise_spec when given, its flicker floor (FlickerFloor) is added to each SEM.
std::vector<StaticInterval> AverageSessionWindows(const Recording& rec, const Session& session,
                                                  double trim_s = 0.0, std::size_t min_samples = 20,
                                                  const ImuModel* noise_spec = nullptr);
/// The means of AverageSessionWindows().
std::vector<PositionMean> AveragePositions(const Recording& rec, const Session& session,
                                           double trim_s = 0.0, std::size_t min_samples = 20,
                                           const ImuModel* noise_spec = nullptr);

/// The magnitude check of a prior against the static means, made before a
/// norm method starts from the prior: with it, every position should read
/// about the reference R (g for accelerometers, Omega for gyros). Throws
/// Error for accelerometers whose mean |a| is not within 0.5 g to 2 g (the
/// columns are in other units than the prior's counts, or the prior is
/// wrong), and for any position outside R/3 to 3 R (a prior far off, or a
/// sensor that cannot sense its reference, e.g. MEMS gyros and Earth rate).
/// @param method names the estimator in the message ("norm-lm", ...).
void CheckInputMagnitude(const std::string& method, Sensor sensor, const std::vector<PositionMean>& positions,
                         double reference, const TriadModel& prior);

}  // namespace strapcal
