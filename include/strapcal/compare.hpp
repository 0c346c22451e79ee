#pragma once
/// @file compare.hpp
/// Side-by-side comparison of calibration results, the paper's view of its
/// Table 4 against Tables 1-2: per channel the scale factor and bias of each
/// method in the paper's units (counts per deg/h or per m/s^2; counts) and in
/// engineering units (ppm, deg/h, ug), their differences with the combined
/// 1-sigma, and, given a truth, each method's error in sigma.
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// One method's estimate of one channel. Scale-factor differences and errors
/// compare |K|: positive means a larger magnitude (the paper's convention).
struct ComparisonEntry {
  std::string method;      ///< label of the result (its method, or the file stem)
  double scale_factor = 0; ///< counts per rad/s | counts per m/s^2
  double scale_factor_paper = 0;  ///< counts per deg/h (gyro) | counts per m/s^2 (accel)
  double scale_factor_sd_ppm = 0;
  double bias_counts = 0, bias_sd_counts = 0;
  double bias_eng = 0, bias_sd_eng = 0;   ///< deg/h (gyro) | ug (accel), = B/K
  // Against truth, when given (NaN otherwise).
  double scale_factor_error_ppm = 0, scale_factor_error_sigma = 0;
  double bias_error_eng = 0, bias_error_sigma = 0;
};

/// A difference between two methods on one channel.
struct ComparisonDifference {
  std::string a, b;        ///< b - a
  double scale_factor_ppm = 0, scale_factor_sd_ppm = 0, scale_factor_sigma = 0;
  double bias_eng = 0, bias_sd_eng = 0, bias_sigma = 0;  ///< deg/h | ug
  bool different_sessions = false;  ///< then bias_sd_eng includes the repeatability
};

struct ComparisonChannel {
  Sensor sensor = Sensor::kGyro;
  int axis = 0;            ///< 0, 1, 2 = x, y, z
  std::optional<double> truth_scale_factor, truth_bias_counts;
  std::vector<ComparisonEntry> entries;
  std::vector<ComparisonDifference> differences;  ///< every later method against the first
};

struct Comparison {
  std::vector<std::string> methods;
  std::vector<ComparisonChannel> channels;
  bool has_truth = false;
  std::string repeatability_note;  ///< shown above the tables when CompareOptions were given
  std::string Table() const;   ///< human-readable tables
  std::string ToJson() const;
  std::string ToCsv() const;   ///< one row per channel and method
};

/// Bias differences between two sessions include the drift of the bias
/// between them, which no calibration of one session can see: give it here
/// (1-sigma per session) and it enters the combined sigma of differences
/// between results of different sources.
struct CompareOptions {
  double gyro_bias_repeatability_radps = 0;  ///< 1-sigma per session (rad/s)
  double accel_bias_repeatability_mps2 = 0;  ///< 1-sigma per session (m/s^2)
  /// Source (session) of the truth: results of other sources get the
  /// repeatability in the sigma of their bias error too. Empty: all are its.
  std::string truth_source;
};

/// Compares results; `labels` name them (defaults: their method). Throws Error
/// when the results are not of the same IMU (a scale factor differs in sign or
/// by more than 10 %) or were taken at sites more than 0.01 deg apart, and
/// when fewer than one result holds a given sensor.
Comparison Compare(const std::vector<CalibrationResult>& results, const std::vector<std::string>& labels,
                   const std::optional<ImuModel>& truth, const CompareOptions& options = {});

}  // namespace strapcal
