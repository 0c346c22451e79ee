#pragma once
/// @file imu_presets.hpp
/// Built-in IMUs for the simulator, and the JSON form of parameter sets
/// (truth.json, factory priors, --imu FILE.json).
#include <cstdint>
#include <string>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// An IMU preset: the nominal (datasheet) values, and the spread from which
/// a unit's true parameters are drawn for a given seed.
struct ImuPreset {
  ImuModel nominal;  ///< datasheet values: the default prior of a calibration
  ImuModel truth;    ///< the simulated unit (drawn from the seed, or fixed)
};

/// Names: paper-fog, nav-fog, tactical-fog, mems.
std::vector<std::string> ImuPresetNames();
/// paper-fog: true K and B are the paper's Tables 1 and 2 (docs/theory.md §2.3),
/// navigation-grade noise. The others draw K, B and E around the nominal
/// values from `seed`. Throws UsageError for an unknown name.
ImuPreset MakeImuPreset(const std::string& name, std::uint64_t seed);

/// JSON text of an IMU's parameters, truth.json's `gyro`/`accel` objects
/// (scale_factor counts per rad/s | counts per m/s^2; bias counts; misalignment
/// 3x3 rad; white_noise_density unit/sqrt(Hz); bias_instability unit;
/// random_walk unit/sqrt(s); second_order 1/(m/s^2); g_sensitivity (rad/s)/(m/s^2);
/// quantization_counts counts).
std::string TriadToJson(const TriadModel& m, int indent = 2);
/// Reads an ImuModel from a JSON file holding `gyro` and/or `accel` objects
/// (truth.json, a factory prior). Missing triads keep `fallback`'s values; in
/// a triad, `scale_factor` and `bias` are required, other fields optional.
/// Throws Error naming the file and the field.
ImuModel LoadImuModel(const std::string& file, const ImuModel& fallback = {});
/// A truth.json for comparisons: its parameters, with each triad's bias
/// replaced by its `session_bias` when present (the turn-on bias plus the mean
/// drift over the session's dwells, which is what a calibration can recover).
ImuModel LoadTruthForComparison(const std::string& file);
ImuModel ImuModelFromJsonText(const std::string& text, const std::string& file, const ImuModel& fallback = {});

}  // namespace strapcal
