#pragma once
/// @file imu_presets.hpp
/// Built-in IMUs for the simulator (their JSON form, truth.json and
/// factory priors, is in sensor_model.hpp).
#include <cstdint>
#include <string>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// Temperature dependence of one triad's bias and scale factor (the
/// simulator's truth; docs/model.md#temperature, docs/simulator.md#temperature),
/// per axis, in dT = T - reference_c (deg C), for the triad's B and K:
///     B(T) = B + b1 dT + b2 dT^2 + r dT/dt      (counts)
///     K(T) = K (1 + 1e-6 (s1 dT + s2 dT^2))     (counts per unit)
/// Zero (the default) is a sensor without temperature terms.
struct TriadThermalTruth {
  double reference_c = 25.0;                                   ///< T0 (deg C): B and K hold here
  Eigen::Vector3d bias_per_c = Eigen::Vector3d::Zero();        ///< b1 (counts per deg C)
  Eigen::Vector3d bias_per_c2 = Eigen::Vector3d::Zero();       ///< b2 (counts per deg C^2)
  Eigen::Vector3d scale_factor_ppm_per_c = Eigen::Vector3d::Zero();   ///< s1 (ppm per deg C)
  Eigen::Vector3d scale_factor_ppm_per_c2 = Eigen::Vector3d::Zero();  ///< s2 (ppm per deg C^2)
  Eigen::Vector3d bias_per_c_per_s = Eigen::Vector3d::Zero();  ///< r (counts per (deg C/s)): gyros' Shupe-like term
  bool any() const;  ///< a coefficient is not zero
  /// The ideal output `y` (counts) of the triad at reference_c, as it is at
  /// temperature `t_c` (deg C) changing at `rate_c_per_s` (deg C/s); `bias` is B (counts).
  Eigen::Vector3d Apply(const Eigen::Vector3d& y, const Eigen::Vector3d& bias, double t_c, double rate_c_per_s) const;
};

/// An IMU preset: the nominal (datasheet) values, and the spread from which
/// a unit's true parameters are drawn for a given seed.
struct ImuPreset {
  ImuModel nominal;  ///< datasheet values: the default prior of a calibration
  ImuModel truth;    ///< the simulated unit (drawn from the seed, or fixed)
  /// Temperature terms of the unit (nav-fog, mems; zero for the others): applied
  /// only with a temperature profile (SimulationOptions::temperature_profile).
  TriadThermalTruth gyro_thermal, accel_thermal;
};

/// The temperature terms of an IMU parameter file (`simulate --imu FILE.json`, a batch
/// unit's "imu", a truth.json): each triad object's optional "thermal" object, with the
/// keys truth.json writes: "reference_c" (deg C), "bias_counts_per_c", "bias_counts_per_c2",
/// "scale_factor_ppm_per_c", "scale_factor_ppm_per_c2" (3 numbers each, absent: 0) and,
/// gyros only, "bias_counts_per_c_per_s". Sets `gyro` and `accel` (zero without it).
/// Throws Error naming the file and the field: an unknown key, not 3 finite numbers.
void ImuThermalFromJsonText(const std::string& text, const std::string& file, TriadThermalTruth* gyro,
                            TriadThermalTruth* accel);
/// An IMU parameter file as a preset: LoadImuModel for truth and nominal, and its thermal terms.
ImuPreset LoadImuPresetFile(const std::string& file);

/// Names: paper-fog, nav-fog, tactical-fog, mems.
std::vector<std::string> ImuPresetNames();
/// paper-fog: true K and B are the paper's Tables 1 and 2 (docs/theory.md §2.3),
/// navigation-grade noise. The others draw K, B and E around the nominal
/// values from `seed`. Throws UsageError for an unknown name.
ImuPreset MakeImuPreset(const std::string& name, std::uint64_t seed);

/// Typical inner lever arms (size effect) of a preset's accelerometer triad:
/// column i is the position of accelerometer i's proof mass relative to the
/// navigation point (body frame, m). paper-fog and nav-fog: 25-mm quartz
/// pendulous accelerometers on three faces of a block, 20-35 mm from its
/// centre; tactical-fog: a smaller block, 10-20 mm; mems and consumer: one
/// die, under 1 mm (docs/simulator.md#lever-arms). Throws UsageError for an
/// unknown name.
Eigen::Matrix3d TypicalAccelLeverArms(const std::string& name);

}  // namespace strapcal
