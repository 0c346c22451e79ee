#pragma once
/// @file settings.hpp
/// Options by name: the CLI's flags as the keys of a JSON object, for front
/// ends that are not a command line (the batch manifest, docs/batch.md; the
/// Python module's keyword arguments, docs/python.md). One parser, so every
/// front end accepts the same names and values and gives the same messages.
///
/// A key is the option's field name, which names its CLI flag as
/// calibrate.hpp says (the name with dashes, less a unit suffix):
/// `trim_s` ↔ `--trim`, `gravity_mps2` ↔ `--gravity`, `rate_hz` ↔ `--rate`.
/// Words take the CLI's words ("norm-lm", "deg/s"), numbers are JSON numbers
/// in the unit the key names, flags are true or false; null means "not given"
/// (the default). Each Apply* changes only the keys present.
///
/// Errors: UsageError. An unknown key: `WHERE: unknown calibrate setting
/// "trim"; expected one of ...`; a value of the wrong type: `WHERE: trim_s:
/// expected a number (s), got "two"`; a bad word or value: the CLI's own
/// message (`unknown method "norm"; expected one of ...`, `invalid option:
/// trim = -1 (s); expected >= 0`). `where` (e.g. "manifest.json: units[3]")
/// prefixes the first two kinds; "" gives the bare message.
#include <string>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/thermal.hpp"

namespace strapcal {

/// The keys of each kind, in the order of the CLI's --help.
std::vector<std::string> ReaderSettingNames();
std::vector<std::string> CalibrateSettingNames();
std::vector<std::string> SimulationSettingNames();

/// Reader settings: format, delimiter, header ("auto", "yes", "no", or
/// true/false), columns ("t=time,gx=4" or {"t": "time", "gx": 4}), time_unit,
/// rate_hz (Hz), gyro_unit, accel_unit, gyro_scale, accel_scale (1),
/// comment_chars, skip_bad_lines. The result is validated (ReaderOptions::Validate).
void ApplyReaderSettings(const std::string& json_object, const std::string& where, ReaderOptions* o);

/// Calibration settings: method, sensor, model, gyro_method, gyro_bias,
/// trim_s (s), max_iterations, accept_weak_design, gravity_mps2 (m/s^2),
/// latitude_deg (deg), height_m (m), accel_calibration (a result file whose
/// accelerometer calibration is used), and the detector's init_s (s),
/// window_samples, multipliers (list), min_duration_s (s), edge_trim_s (s),
/// min_intervals. The result is validated (CalibrateOptions::Validate).
/// Relative paths are taken from `base_dir` ("" = as given).
void ApplyCalibrateSettings(const std::string& json_object, const std::string& where, CalibrateOptions* o,
                            const std::string& base_dir = "");

/// Thermal settings (the flags of `calibrate --thermal`, thermal.hpp): bias_order,
/// scale_factor_order (0, 1, 2 or "auto"), rate_term (--thermal-rate-term),
/// reference_c (deg C), margin_c (deg C), group_positions (one ramp session),
/// temperature_column. Validated (ThermalOptions::Validate).
std::vector<std::string> ThermalSettingNames();
void ApplyThermalSettings(const std::string& json_object, const std::string& where, ThermalOptions* o);

/// Everything one simulation needs, as `strapcal simulate` resolves its flags.
struct SimulationSpec {
  std::string procedure = "best6";  ///< preset name or JSON file
  std::string imu = "paper-fog";    ///< preset name or JSON parameter file
  double latitude_deg = 43.88;      ///< (deg)
  double height_m = 220;            ///< (m)
  std::optional<double> gravity_mps2;  ///< local gravity (m/s^2) instead of normal gravity
  double turn_rate_deg_s = 10;      ///< table rate of the "rate" procedure (deg/s)
  double turns = 5;                 ///< whole turns per run of the "rate" procedure (1)
  SimulationOptions options;        ///< seed, dwell_s, rate_hz, placement_error_deg, output, temperature ...
  /// The site, the procedure and the IMU (truth drawn from the seed) these name.
  /// Throws UsageError/Error as `strapcal simulate` does for unknown presets and bad files.
  Site ResolveSite() const;
  Procedure ResolveProcedure() const;
  ImuPreset ResolveImu() const;
};

/// Simulation settings: procedure, imu, seed, latitude_deg, height_m,
/// gravity_mps2, dwell_s, rate_hz, placement_error_deg, turn_rate_deg_s,
/// turns, output ("rates", "increments"), temperature, and slew_rate_deg_s,
/// min_slew_s, spin_up_s, temperature_profile ("none", "constant", "soak", "ramp",
/// "cycle"), temperature_c (deg C), ramp_c_per_min (deg C per min). Validated (SimulationOptions::Validate).
/// Relative file names of procedure and imu are taken from `base_dir`.
void ApplySimulationSettings(const std::string& json_object, const std::string& where, SimulationSpec* s,
                             const std::string& base_dir = "");

/// Runs the simulation `spec` names into memory: the samples (t in s, outputs
/// in counts, exactly as simulated, before imu.csv's rounding to 4 decimals)
/// into `rec` (source "simulated IMU on PROCEDURE, seed N"), the temperature
/// (deg C) into `temp_c` when asked and given. Returns the session; fills `truth`.
Session SimulateRecording(const SimulationSpec& spec, Recording* rec, SimulationTruth* truth = nullptr,
                          std::vector<double>* temp_c = nullptr);

}  // namespace strapcal
