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

}  // namespace strapcal
