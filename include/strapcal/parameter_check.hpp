#pragma once
/// @file parameter_check.hpp
/// One validator for every parameter set strapcal reads: calibration results,
/// factory priors, IMU parameter files (--imu, truth.json) and the sites in
/// them. A set is usable when every number is finite, every scale factor is
/// non-zero and small enough that the simulator's integer outputs cannot
/// saturate, the misalignment I + E can be inverted, the second-order term
/// x + K2 x^2 can be inverted over the sensor's full range, and every noise
/// figure and 1-sigma is non-negative. See docs/parameter_check.md.
#include <optional>
#include <string>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// The range a triad's parameters must hold over: 35 rad/s (2000 deg/s) for
/// gyros, 160 m/s^2 (16 g) for accelerometers (SI units).
double SensorRange(Sensor s);
/// The largest |scale factor| (counts per rad/s | counts per m/s^2) and |bias|
/// (counts) accepted: with them, every output over SensorRange stays within
/// 2^53 counts, exact in a double and in the simulator's 64-bit integers.
inline constexpr double kMaxScaleFactor = 1e12;
inline constexpr double kMaxBiasCounts = 1e14;
/// The smallest |scale factor| accepted (counts per unit): below it, 1/K overflows the unit's range.
inline constexpr double kMinScaleFactor = 1e-12;

/// What is wrong with a parameter set: the field (e.g. "scale_factor[0]") and
/// what was expected and found, with units.
struct ParameterProblem {
  std::string field, what;
};

/// A triad model (truth, prior, --imu): every field above; noise figures and
/// quantization non-negative, g-sensitivity finite and below 1 (rad/s)/(m/s^2).
std::optional<ParameterProblem> CheckTriadModel(const TriadModel& m, Sensor s);
/// A calibration's triad: its estimates (scale factor, bias, misalignment,
/// second order) usable as above when `estimates` is true (a converged triad);
/// its 1-sigma values non-negative (or NaN: not estimated) always.
std::optional<ParameterProblem> CheckTriadCalibration(const TriadCalibration& c, bool estimates);
/// A site: latitude within [-90, 90] deg, height within [-12, 100] km, gravity
/// 9.0 to 10.5 m/s^2 (0: not known), Earth rate 0 to 0.001 rad/s.
std::optional<ParameterProblem> CheckSite(const Site& s);

/// The triad `s` of the calibration in `file`, for `purpose` (e.g. "apply"):
/// throws Error naming the file unless it is there and converged.
const TriadCalibration& UsableTriad(const CalibrationResult& r, Sensor s, const std::string& file,
                                    const std::string& purpose);

}  // namespace strapcal
