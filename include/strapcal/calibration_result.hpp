#pragma once
/// @file calibration_result.hpp
/// The result of any calibration method, for one triad and for an IMU,
/// and its JSON form ("strapcal-calibration", version 1). Field names and
/// units are those of truth.json, so the two compare directly.
#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/earth.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// One iteration of an estimator, for the convergence plots.
struct IterationTrace {
  Eigen::Vector3d lambda = Eigen::Vector3d::Ones();  ///< scale-factor coefficient (1), -> 1
  Eigen::Vector3d mu = Eigen::Vector3d::Zero();      ///< bias step (counts), -> 0
  double rms_norm_error = 0;                          ///< rms of |u_hat| - R over positions (unit)
};

/// Per-position residual after calibration.
struct PositionResidual {
  std::string label;
  double norm_before = 0;   ///< |u| - R with the prior (unit)
  double norm_after = 0;    ///< |u| - R with the estimate (unit)
  double sigma = 0;         ///< 1-sigma of that residual from the measured noise (unit)
  double extra = 0;         ///< method-specific second residual (tilt-aided: horizontal), (unit)
};

/// Calibration of one triad.
struct TriadCalibration {
  Sensor sensor = Sensor::kAccel;
  std::string model = "m6";            ///< "m6", "m9", "m12q", "full" ...
  Eigen::Vector3d scale_factor = Eigen::Vector3d::Ones();   ///< counts per unit, signed
  Eigen::Vector3d bias = Eigen::Vector3d::Zero();           ///< counts
  Eigen::Vector3d scale_factor_sd = Eigen::Vector3d::Zero();///< 1-sigma (counts per unit)
  Eigen::Vector3d bias_sd = Eigen::Vector3d::Zero();        ///< 1-sigma (counts)
  std::optional<Eigen::Matrix3d> misalignment;     ///< E (rad), same convention as truth
  std::optional<Eigen::Matrix3d> misalignment_sd;  ///< 1-sigma (rad)
  std::optional<Eigen::Vector3d> second_order;     ///< K2 (1/unit)
  std::optional<Eigen::Vector3d> second_order_sd;
  bool converged = false;
  int iterations = 0;
  std::string termination;              ///< e.g. "CONVERGENCE (max|lambda-1| 3e-13 <= 1e-10)"
  std::vector<IterationTrace> trace;
  std::vector<PositionResidual> residuals;
  // Model check: chi2 = sum (r/sigma)^2 with dof = P - n (or 3P - n ...).
  double chi2 = 0;
  int dof = 0;
  double chi2_p_value = 1;              ///< P(X > chi2) under the model
  bool model_rejected = false;          ///< chi2 above the 99 % quantile
  std::vector<std::string> parameter_names;
  Eigen::MatrixXd covariance;           ///< of parameters in parameter_names order (their units)
  Eigen::VectorXd dilution;             ///< sqrt(diag(F~^-1)), normalized (docs/theory.md §6.2)
  double condition_number = 0;          ///< of the normalized Fisher matrix
  std::vector<std::string> warnings;
};

/// Result of a calibration run, both triads optional.
struct CalibrationResult {
  std::string method;                   ///< "norm-iterative", "norm-lm", "tilt-aided", "rate", ...
  Site site;
  std::string source;                   ///< session directory or recording
  std::optional<TriadCalibration> gyro;
  std::optional<TriadCalibration> accel;
  std::vector<std::string> warnings;

  /// One line per triad, like Ceres' BriefReport.
  std::string BriefReport() const;
  /// Tables with units (SI, counts and engineering units), termination and model check.
  std::string FullReport() const;
};

/// JSON I/O of results (format "strapcal-calibration", version 1).
std::string ToJson(const CalibrationResult& r);
CalibrationResult CalibrationFromJson(const std::string& text, const std::string& file_for_messages);
CalibrationResult LoadCalibration(const std::string& file);

}  // namespace strapcal
