#pragma once
/// @file sensor_model.hpp
/// Error model of one sensor triad (gyro or accelerometer) and of an IMU.
///
/// Model, in device units (counts), for the true input u (rad/s or m/s^2)
/// and specific force f (m/s^2), element-wise products written as ∘:
///
///     y = K∘[(I + E) u + K2∘u∘u + G f] + B + K∘(noise)
///
/// Row i of (I + E) is the sensing axis of sensor i in the body frame, so
/// E (zero diagonal, 6 small angles, rad) is the misalignment. Only its
/// symmetric (non-orthogonal) part is visible to a norm method; its
/// rotational part is indistinguishable from attitude (docs/theory.md §5.2).
/// The paper's simplified model is E = 0, K2 = 0, G = 0.
#include <Eigen/Core>
#include <string>

namespace strapcal {

/// The IEEE Std 952 reading of bias instability B: the flat floor of the
/// Allan deviation of flicker noise is 0.664 B (1).
inline constexpr double kBiasInstabilityAdev = 0.664;

/// Which triad.
enum class Sensor { kGyro, kAccel };
const char* ToString(Sensor s);  ///< "gyro" or "accel"
/// Physical unit of a triad's input, for messages: "rad/s" or "m/s^2".
const char* InputUnit(Sensor s);

/// True (or nominal) parameters of one triad. Defaults are an ideal sensor
/// with unit scale factor.
struct TriadModel {
  Eigen::Vector3d scale_factor = Eigen::Vector3d::Ones();  ///< K (counts per rad/s | counts per m/s^2), signed
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();          ///< B (counts)
  Eigen::Matrix3d misalignment = Eigen::Matrix3d::Zero();  ///< E (rad), zero diagonal
  Eigen::Vector3d second_order = Eigen::Vector3d::Zero();  ///< K2 (1/(m/s^2)), accelerometers
  /// Spread of K2 a datasheet gives (1/(m/s^2)), accelerometers, a prior's
  /// figure: the σ of a model that leaves K2 out includes the error an
  /// unseen K2 of this size makes (docs/theory.md §15.9). 0 = not given.
  Eigen::Vector3d second_order_sd = Eigen::Vector3d::Zero();
  /// Spread of each misalignment angle E_ij a datasheet gives (rad, zero
  /// diagonal), a prior's figure: the σ of a model that leaves the misalignment
  /// out (m6) includes the error an unseen E of this size makes, and the
  /// estimate loses its mean (docs/theory.md §15.9, (64)-(65)). 0 = not given.
  Eigen::Matrix3d misalignment_sd = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d g_sensitivity = Eigen::Matrix3d::Zero(); ///< G ((rad/s)/(m/s^2)), gyros
  Eigen::Vector3d white_noise_density = Eigen::Vector3d::Zero();  ///< ARW/VRW (unit/sqrt(Hz))
  Eigen::Vector3d bias_instability = Eigen::Vector3d::Zero();     ///< flicker floor B, ADEV min = kBiasInstabilityAdev B (unit)
  Eigen::Vector3d random_walk = Eigen::Vector3d::Zero();          ///< rate/accel random walk K: ADEV = K sqrt(tau/3) (unit/sqrt(s))
  Eigen::Vector3d quantization_counts = Eigen::Vector3d::Zero();  ///< output step (counts); 0 = continuous

  /// Ideal output without noise for input u and specific force f (counts).
  Eigen::Vector3d Output(const Eigen::Vector3d& u, const Eigen::Vector3d& f) const;
  /// Inverse of the deterministic linear part, ignoring K2 and G:
  /// u = (I + E)^-1 diag(1/K) (y - B) (unit).
  Eigen::Vector3d Input(const Eigen::Vector3d& y) const;
};

/// The same triad written in the triangular convention a norm method can
/// identify (docs/theory.md §5.2): (I + E)^-1 diag(1/K) = Q T diag(1/K'), with Q
/// a rotation and T unit upper triangular; returns K' as scale_factor and
/// E' = T^-1 - I (strictly upper triangular) as misalignment. Other fields
/// are copied. Use it to compare a truth with a norm-m9 estimate.
TriadModel TriangularEquivalent(const TriadModel& m);

/// A whole IMU: both triads and a name.
struct ImuModel {
  std::string name;
  TriadModel gyro;
  TriadModel accel;
  const TriadModel& triad(Sensor s) const { return s == Sensor::kGyro ? gyro : accel; }
  TriadModel& triad(Sensor s) { return s == Sensor::kGyro ? gyro : accel; }
};

// ---- JSON form of parameter sets (truth.json, factory priors, --imu FILE.json)

/// JSON text of an IMU's parameters, truth.json's `gyro`/`accel` objects
/// (scale_factor counts per rad/s | counts per m/s^2; bias counts; misalignment
/// 3x3 rad; white_noise_density unit/sqrt(Hz); bias_instability unit;
/// random_walk unit/sqrt(s); second_order 1/(m/s^2); second_order_sd 1/(m/s^2), written
/// only when not 0; misalignment_sd (rad; 3x3 with a zero diagonal, or one number for all
/// six angles when read), written only when not 0; g_sensitivity (rad/s)/(m/s^2);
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
