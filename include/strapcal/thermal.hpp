#pragma once
/// @file thermal.hpp
/// Temperature terms of the error model (docs/thermal.md, docs/model.md#temperature):
/// per axis of each triad, the bias and the scale factor as polynomials in
/// dT = T - T0 (deg C), order 0 to 2 each (chosen, or by a significance
/// test), and for gyros optionally a term in the temperature rate dT/dt:
///
///     B(T) = b0 + b1 dT + b2 dT^2 + r dT/dt     (counts; counts/deg C, counts/deg C^2, counts/(deg C/s))
///     K(T) = k0 + k1 dT + k2 dT^2               (counts per unit; reported also as ppm/deg C, ppm/deg C^2)
///
/// Fitted across several calibrations (each session calibrated as any other,
/// each at the mean of its temp_c column) by weighted least squares with the
/// sessions' reported 1-sigma; the fit gives each coefficient's 1-sigma. The
/// design check refuses an order the temperatures cannot determine, naming
/// the term. Applied (`strapcal apply`) from each sample's temp_c, within the
/// calibrated range plus a stated margin.
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/reader.hpp"

namespace strapcal {

/// The default name of the temperature column (deg C), as `strapcal simulate` writes it.
inline constexpr const char* kTemperatureColumn = "temp_c";

/// A recording's temperature column.
struct TemperatureSeries {
  std::string source;           ///< the file
  std::vector<double> t_s;      ///< time of each sample (s; the sample index / rate without a time column)
  std::vector<double> temp_c;   ///< temperature (deg C)
};

/// Reads the column `column` (a header name, case-insensitive; deg C) and the
/// time column of a delimited table with a header, using `reader`'s
/// delimiter, comment characters and time unit. Throws Error naming the
/// file: no such column (with the columns there are), a field that is empty,
/// not a number or not finite (file:line:column), a temperature outside -100
/// to 200 deg C, no rows.
TemperatureSeries ReadTemperatureColumn(const std::string& file, const ReaderOptions& reader,
                                        const std::string& column = kTemperatureColumn);

/// What one session contributes to a thermal fit.
struct ThermalSession {
  std::string source;             ///< its session directory or recording
  CalibrationResult calibration;  ///< calibrated as any session (must have converged)
  double temperature_c = 0;       ///< mean of its temperature column (deg C)
  double temperature_sd_c = 0;    ///< standard deviation of the column (deg C)
  double min_c = 0, max_c = 0;    ///< its range (deg C)
  double rate_c_per_s = 0;        ///< least-squares slope of the column against time (deg C/s)
};
/// The temperature figures of a session from its column (mean, sd, range, slope).
void MeasureTemperature(const TemperatureSeries& series, ThermalSession* session);

/// One coefficient set: c0 + c1 dT + ... + c_order dT^order [+ r dT/dt].
struct ThermalPolynomial {
  int order = 0;                    ///< 0 to 2
  bool rate_term = false;           ///< the last coefficient multiplies dT/dt
  Eigen::VectorXd coefficients;     ///< c0..c_order (unit, unit/deg C, unit/deg C^2), then r (unit/(deg C/s))
  Eigen::MatrixXd covariance;       ///< of `coefficients` (their units squared)
  double chi2 = 0;                  ///< sum of squared weighted residuals of the fit (1)
  int dof = 0;                      ///< sessions less coefficients
  double p_value = 1;               ///< P(X > chi2) under the model (1)
  bool scaled = false;              ///< covariance scaled by chi2/dof (the sessions scatter more than their sigma say)
  std::string choice;               ///< why this order (one sentence)

  double Value(double dt_c, double rate_c_per_s = 0) const;   ///< the polynomial (unit)
  double ValueSd(double dt_c, double rate_c_per_s = 0) const; ///< its 1-sigma (unit)
  Eigen::VectorXd Sd() const;                                  ///< 1-sigma of each coefficient
  /// Coefficient k (1 or 2) relative to c0 (ppm per deg C^k) and its 1-sigma
  /// by first-order propagation; 0 when k > order.
  double Ppm(int k, double* sd = nullptr) const;
};

/// The thermal terms of one axis: bias (counts) and scale factor (counts per unit).
struct ThermalAxis {
  ThermalPolynomial bias;
  ThermalPolynomial scale_factor;
};

/// The thermal terms of a triad.
struct TriadThermal {
  Sensor sensor = Sensor::kAccel;
  std::array<ThermalAxis, 3> axes;
};

/// One session's (or ramp group's) calibration as the fit saw it, for the report's chart.
struct ThermalPoint {
  struct Triad {
    Eigen::Vector3d bias, bias_sd;                  ///< (counts)
    Eigen::Vector3d scale_factor, scale_factor_sd;  ///< (counts per unit)
  };
  double temperature_c = 0;   ///< (deg C)
  double rate_c_per_s = 0;    ///< (deg C/s)
  std::optional<Triad> gyro, accel;
};

/// What `apply` needs: the terms, their reference and their valid range.
struct ThermalModel {
  double reference_c = 25;     ///< T0 (deg C)
  double min_c = 0, max_c = 0; ///< the calibrated range: the sessions' temperatures (deg C)
  /// How far beyond the range apply still goes without being told (deg C).
  double extrapolation_margin_c = 5;
  /// Window of the dT/dt estimate in apply (s): a least-squares slope over the last this many seconds.
  double rate_window_s = 60;
  std::optional<TriadThermal> gyro, accel;
  /// The sessions' calibrations the terms were fitted to (the file's thermal.sessions; empty when it has none).
  std::vector<ThermalPoint> points;
  bool HasRateTerm() const;
};

/// Options of FitThermal / CalibrateThermal. Each names its CLI flag.
struct ThermalOptions {
  int bias_order = -1;          ///< --thermal-bias-order 0..2; -1 = chosen by the significance test
  int scale_factor_order = -1;  ///< --thermal-scale-factor-order 0..2; -1 = chosen by the significance test
  bool gyro_rate_term = false;  ///< --thermal-rate-term: a gyro bias term in dT/dt (needs sessions at different rates)
  std::optional<double> reference_c;  ///< --thermal-reference-c: T0 (deg C); default the sessions' mean, rounded to 1 deg C
  double min_separation_c = 1.0;  ///< --thermal-min-separation-c: temperatures closer than this are one level (deg C)
  double min_span_c = 5.0;        ///< --thermal-min-span-c: a term of order >= 1 needs this span (deg C)
  double min_rate_spread_c_per_s = 0.002;  ///< the dT/dt term needs the sessions' rates this far apart (deg C/s)
  double significance = 0.01;     ///< a higher order is kept when its chi-square drop has p below this (1)
  double extrapolation_margin_c = 5.0;  ///< --thermal-margin-c: written to the file (deg C)
  double rate_window_s = 60;      ///< written to the file: apply's dT/dt window (s)
  std::string temperature_column = kTemperatureColumn;  ///< --temperature-column
  /// One session on a ramp: its rests are grouped in time order, this many per group
  /// (--thermal-group-positions); 0 = the period of the positions' labels (one pass of
  /// a repeated procedure).
  int group_positions = 0;
  /// One session on a ramp: how many times the groups are recalibrated with each sample
  /// brought to its group's temperature by the fit before (1).
  int ramp_iterations = 2;
  std::string Validate() const;   ///< empty when valid
};

/// The result of a thermal calibration.
struct ThermalResult {
  CalibrationStatus status = CalibrationStatus::kNotRun;
  std::string message = "FitThermal() was not called.";
  std::vector<ThermalSession> sessions;
  ThermalModel model;
  /// The calibration at T0: the scale factors and biases are the fit's c0 (with
  /// their sigma); the other terms (misalignment ...) are those of the session
  /// nearest T0. Written with `model` by ToJson.
  CalibrationResult reference;
  std::vector<std::string> warnings;
  bool converged() const { return status == CalibrationStatus::kConverged; }
  std::string BriefReport() const;  ///< one line
  std::string FullReport() const;   ///< the sessions and each coefficient with its 1-sigma, in counts and ppm
};

/// The design check of one term: "" when the sessions at `temps_c` (deg C) and
/// `rates_c_per_s` (deg C/s) determine a polynomial of `order` (with a dT/dt
/// term when `rate_term`); else why not, naming `term` (e.g. "gyro bias") and
/// what to do.
std::string ThermalDesignProblem(const std::vector<double>& temps_c, const std::vector<double>& rates_c_per_s,
                                 int order, bool rate_term, const ThermalOptions& options, const std::string& term);

/// Weighted least squares of `values` (unit) with 1-sigma `sds` at `temps_c`
/// and `rates_c_per_s` for dT = T - reference_c; no checks (the design check is the caller's).
ThermalPolynomial FitThermalPolynomial(const std::vector<double>& temps_c, const std::vector<double>& rates_c_per_s,
                                       const std::vector<double>& values, const std::vector<double>& sds,
                                       double reference_c, int order, bool rate_term);

/// Fits the thermal terms of every triad that all sessions calibrated.
/// UsageError for invalid options; a result with kRefusedWeakDesign naming the
/// term when the temperatures cannot determine an order asked for (or fewer
/// than 2 sessions), kFailed when a session did not converge.
ThermalResult FitThermal(const std::vector<ThermalSession>& sessions, const ThermalOptions& options);

/// `strapcal calibrate INPUT... --thermal`: each input (a session directory or
/// session.json, or a recording file) calibrated by CalibrateInput, its
/// temperature from its recording's column, then FitThermal. One input: CalibrateThermalRamp.
ThermalResult CalibrateThermal(const std::vector<std::string>& inputs, const CalibrateOptions& calibrate,
                               const ThermalOptions& options, const Prior& prior = {},
                               const ReaderOverride& reader = {});

/// One session whose temperature changes through its rests (a ramp, or a cycle up and
/// back): its positions are grouped in time order (options.group_positions per group),
/// each group calibrated as a session of its own at the mean temperature and the
/// temperature rate of its rests, and the thermal terms fitted jointly across the
/// groups by FitThermal with each group's 1-sigma. Within a group the temperature
/// moves: the groups are then recalibrated ramp_iterations times with every sample
/// brought to its group's temperature by the previous fit (y' = (y - B(T)) K(Tg)/K(T) +
/// B(Tg)), so that each group holds one temperature. The design check applies to the
/// groups' temperatures and rates. Throws Error when the input is not a session, when
/// the groups cannot be formed (naming --thermal-group-positions).
ThermalResult CalibrateThermalRamp(const std::string& input, const CalibrateOptions& calibrate,
                                   const ThermalOptions& options, const Prior& prior = {},
                                   const ReaderOverride& reader = {});

/// The JSON of a thermal calibration: the "strapcal-calibration" file of
/// `reference` with a "thermal" object (reference, range, margin, each term).
std::string ToJson(const ThermalResult& r);
/// The "thermal" object of a calibration file, or nullopt when it has none.
/// Throws Error naming the file and the field on bad content.
std::optional<ThermalModel> ThermalModelFromJsonText(const std::string& text, const std::string& file);
std::optional<ThermalModel> LoadThermalModel(const std::string& file);

/// Corrects raw outputs for temperature, for CalibratedInput / ApplyCalibration
/// with the file's triads (whose scale factor and bias are c0): y' such that
/// (y' - b0)/k0 = (y - B(T))/K(T), per axis. Keeps the last rate_window_s of
/// temperatures for dT/dt when the model has a rate term.
class ThermalCorrector {
 public:
  /// `allow_extrapolation_c`: how far beyond the range to go (deg C); nullopt = the file's margin.
  ThermalCorrector(const ThermalModel& model, std::optional<double> allow_extrapolation_c = std::nullopt);
  /// "" when `temp_c` (deg C) is within the range plus the margin, else the
  /// message (what the range is, the margin, the flag that allows it).
  std::string RangeProblem(double temp_c) const;
  /// Corrects one sample at time t_s (s) and temperature temp_c (deg C), in place (counts).
  void Correct(double t_s, double temp_c, Eigen::Vector3d* y_gyro, Eigen::Vector3d* y_accel);

 private:
  ThermalModel m_;
  double margin_c_;
  bool has_rate_ = false;
  std::pair<double, double> origin_{0, 0};       // first (t, T)
  std::vector<std::pair<double, double>> hist_;  // (t, T) less origin_, within the rate window from head_
  std::size_t head_ = 0;
  std::array<double, 5> sums_{};                 // n, sum t, sum T, sum t^2, sum t T over the window
};

}  // namespace strapcal
