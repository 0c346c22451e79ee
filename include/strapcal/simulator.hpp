#pragma once
/// @file simulator.hpp
/// Simulator of IMU recordings with known truth (docs/theory.md §11): static
/// dwells and rotations joined by real slews, Earth rate and gravity at the
/// site, the full sensor error model, white noise, bias instability (a sum of
/// Gauss-Markov processes), random walk and quantization with remainder carry.
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/session.hpp"

namespace strapcal {

/// What each sample holds.
enum class SampleOutput {
  kRates,       ///< the outputs at the sample time t (counts): gx..az
  kIncrements,  ///< the integral of the outputs over the sample interval (t - 1/rate, t] (counts·s):
                ///< dtheta_x..dv_z; the exact integrals of the true motion through the error model
};
const char* ToString(SampleOutput o);  ///< "rates", "increments"
/// Parses "rates" or "increments"; throws UsageError naming both.
SampleOutput ParseSampleOutput(const std::string& word);

/// The stochastic state of a simulated unit (opaque): the six channels' noise
/// processes (white noise stream, bias-instability Gauss-Markov components,
/// random walk) and the quantization carry. Shared by consecutive Simulate()
/// calls, it makes them one continuous recording of the same unit.
struct SimulationNoiseState;

/// What the last sample drawn with a noise state held (after a Simulate() with it).
struct NoiseSample {
  Eigen::Vector3d gyro_drift = Eigen::Vector3d::Zero();   ///< bias instability + random walk (counts)
  Eigen::Vector3d accel_drift = Eigen::Vector3d::Zero();  ///< bias instability + random walk (counts)
  int static_step = -1;  ///< the procedure step of the static dwell it was in; -1: moving, or no sample yet
};
/// Thread-compatible (not synchronised): read it from the sink of the Simulate() that uses the state.
NoiseSample LastNoiseSample(const SimulationNoiseState& state);

/// How the unit's temperature runs through a simulated session (docs/simulator.md#temperature).
enum class TemperatureProfile {
  kNone,      ///< no temperature terms applied (with `temperature`: the legacy warm-up column only)
  kConstant,  ///< T = temperature_c throughout (an oven-stabilised unit)
  kSoak,      ///< T = temperature_c throughout: the unit soaked in a chamber at that temperature (one per session)
  kRamp,      ///< T = temperature_c + ramp_c_per_min * t / 60
  /// Up and back: T = temperature_c + ramp_c_per_min * t / 60 to the middle of the
  /// session, then down at the same rate (dT/dt changes sign: the one profile in which
  /// a gyro's dT/dt term is separable from its bias in one session).
  kCycle,
};
const char* ToString(TemperatureProfile p);  ///< "none", "constant", "soak", "ramp", "cycle"
/// Parses the words of ToString; throws UsageError naming them.
TemperatureProfile ParseTemperatureProfile(const std::string& word);

struct SimulationOptions {
  std::uint64_t seed = 1;
  double dwell_s = 300;             ///< default static dwell (s), for steps without their own
  double rate_hz = 200;             ///< output rate (Hz)
  double slew_rate_deg_s = 20;      ///< mean rate of slews between positions (deg/s)
  double min_slew_s = 4;            ///< shortest slew (s)
  double spin_up_s = 2;             ///< rate ramp before and after a rotation (s)
  /// 1-sigma per-axis placement error of each position (deg): 0.0014 (5 arcsec)
  /// for a precision table, 0.5-2 for positions set by hand.
  double placement_error_deg = 5.0 / 3600.0;
  bool temperature = false;         ///< add a temp_c column (deg C); without a profile the model has no temperature terms
  /// Not kNone: the unit's temperature follows this profile, its truth
  /// temperature terms (ImuPreset::gyro_thermal, accel_thermal) apply, and the temp_c column
  /// (always written then) reads the temperature with 0.01 deg C 1-sigma noise.
  TemperatureProfile temperature_profile = TemperatureProfile::kNone;
  double temperature_c = 25.0;      ///< start (ramp) or constant temperature (deg C), -60 to 125
  double ramp_c_per_min = 0.5;      ///< ramp rate (deg C per min), |rate| <= 10
  /// Rates (instantaneous outputs) or increments (their integral over each
  /// sample interval, as a pulse-output FOG gives; quantization then applies
  /// to the increment, in counts·s).
  SampleOutput output = SampleOutput::kRates;
  /// Null (the default): the noise starts afresh from the seed. Given and
  /// empty (from MakeNoiseState()): Simulate
  /// draws it from the seed and leaves it in its final state, also when the
  /// sink throws (the sample whose sink threw has its noise drawn). Given
  /// and drawn already: Simulate continues it (the seed then sets only the
  /// placement errors, turns and temperature, and the noise figures stay
  /// those it was drawn with), so that consecutive calls are
  /// one unit whose drift goes on; the rate must be the one it was drawn at.
  std::shared_ptr<SimulationNoiseState> noise_state;
  /// Inner lever arms (size effect): column i is the position of accelerometer
  /// i relative to the navigation point (body frame, m), which turns and
  /// moves as the procedure says; accelerometer i senses the specific force
  /// at its own place, f + w x (w x r_i) + dw/dt x r_i. Zero (the default):
  /// all three at the navigation point, and the bytes are those without
  /// this option. Typical values: TypicalAccelLeverArms() (imu_presets.hpp).
  Eigen::Matrix3d accel_lever_arms_m = Eigen::Matrix3d::Zero();
  std::string Validate() const;     ///< empty when valid
};

/// An empty noise state for SimulationOptions::noise_state.
std::shared_ptr<SimulationNoiseState> MakeNoiseState();

/// What the simulator knows and the calibration does not.
struct SimulationTruth {
  ImuModel imu;                            ///< true parameters
  Site site;
  std::uint64_t seed = 0;
  std::vector<std::string> labels;         ///< per procedure step
  std::vector<Eigen::Matrix3d> c_b_n_true; ///< true attitude per step (at its start)
  /// Mean bias over the static dwells (counts): the turn-on bias plus the mean
  /// of bias instability and random walk there. A calibration of this session
  /// can recover this, not the turn-on bias alone.
  Eigen::Vector3d gyro_session_bias = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel_session_bias = Eigen::Vector3d::Zero();
  SampleOutput output = SampleOutput::kRates;  ///< what imu.csv holds ("samples" in truth.json when increments)
  TemperatureProfile temperature_profile = TemperatureProfile::kNone;  ///< the profile simulated
  TriadThermalTruth gyro_thermal, accel_thermal;  ///< the unit's temperature terms (applied with a profile)
  double temperature_mean_c = 0;           ///< mean true temperature over the samples (deg C)
  double temperature_min_c = 0, temperature_max_c = 0;  ///< its range (deg C)
  /// The inner lever arms simulated (SimulationOptions::accel_lever_arms_m; m):
  /// "accel_lever_arms_m" in truth.json when not zero.
  Eigen::Matrix3d accel_lever_arms_m = Eigen::Matrix3d::Zero();
};

/// Receives each sample: time (s), gyro and accel outputs (counts; increments:
/// counts·s over the interval ending at t), temperature (deg C).
using SampleSink = std::function<void(double t_s, const Eigen::Vector3d& gyro, const Eigen::Vector3d& accel,
                                      double temp_c)>;

/// Runs the procedure and streams samples to `sink`. Returns the session
/// (what a calibration command may know) and fills `truth`.
Session Simulate(const ImuPreset& imu, const Procedure& procedure, const Site& site,
                 const SimulationOptions& options, const SampleSink& sink, SimulationTruth* truth);

/// Simulate and write DIR/imu.csv, DIR/truth.json, DIR/session.json, each
/// atomically. Creates DIR if needed. Returns the session.
Session SimulateToDirectory(const ImuPreset& imu, const Procedure& procedure, const Site& site,
                            const SimulationOptions& options, const std::string& dir, SimulationTruth* truth = nullptr);

/// JSON text of truth.json.
std::string TruthToJson(const SimulationTruth& t, const std::string& procedure_name);

/// Allan deviation floor of strapcal's bias-instability process per unit
/// sigma of each Gauss-Markov component; the simulator scales by
/// 0.664 B / this so the ADEV plateau (3 s to 300 s) sits at 0.664 B.
double GaussMarkovSumPlateau();

/// One first-order Gauss-Markov component of the bias-instability process.
struct GaussMarkovComponent {
  double tau_s = 0;   ///< correlation time (s)
  double sigma = 0;   ///< stationary 1-sigma (unit of the floor)
};
/// strapcal's model of bias instability with floor B (unit): the components
/// whose sum the simulator draws (T_c 0.32 s to 681 s, flat Allan deviation
/// 0.664 B from 3 s to 300 s). Estimators that carry the drift as states use
/// the same model of a noise specification.
std::vector<GaussMarkovComponent> BiasInstabilityComponents(double bias_instability);

/// 1-sigma error of a `window_s` average of the simulator's bias-instability
/// process with floor B (unit): larger than 0.664 B, since flicker noise
/// correlated over more than the window does not average out.
double BiasInstabilityWindowSd(double bias_instability, double window_s);

/// An upper bound of the recording's length (s) that Simulate() would give:
/// every step with its longest slew, for a size check before writing.
double EstimatedDuration(const Procedure& procedure, const SimulationOptions& options);

}  // namespace strapcal
