#pragma once
/// @file batch.hpp
/// Calibration of a production batch: many units, one per IMU serial number,
/// each a session (directory or session.json with its recording), recording
/// files (with a session file, or alone with detected rests) or a simulation,
/// calibrated in parallel on all cores. Each unit gets its result (or failure
/// record) and a row of the summary: its figures in engineering units and
/// pass or fail against the manifest's limits (scale-factor change since the
/// previous calibration in ppm, bias in deg/h and ug, chi-square p-value).
/// A unit that fails is reported and never stops the batch; a batch that is
/// interrupted and run again skips the units already done. The manifest
/// format, the files written and the summary's columns: docs/batch.md.
///
/// Every unit goes through CalibrateInput() or Simulate() and Calibrate()
/// (calibrate.hpp, settings.hpp), exactly as `strapcal calibrate` would.
#include <Eigen/Core>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/thermal.hpp"
#include "strapcal/settings.hpp"

namespace strapcal {

/// Limits of a unit's calibration; a limit not given is not checked. Each
/// check takes the largest magnitude over the three axes.
struct BatchLimits {
  std::optional<double> max_gyro_scale_factor_change_ppm;   ///< |K/K_prev| - 1 against `previous` (ppm)
  std::optional<double> max_accel_scale_factor_change_ppm;  ///< (ppm)
  std::optional<double> max_gyro_bias_degph;                ///< |B/K| (deg/h)
  std::optional<double> max_accel_bias_ug;                  ///< |B/K| (ug)
  std::optional<double> max_gyro_bias_change_degph;         ///< B/K - B_prev/K_prev (deg/h)
  std::optional<double> max_accel_bias_change_ug;           ///< (ug)
  std::optional<double> min_chi2_p_value;                   ///< each triad's model check p-value (1)
};

/// One unit of a manifest, resolved (defaults merged, paths made absolute or
/// relative to the manifest's directory).
struct BatchUnit {
  std::string serial;                 ///< unique; also its file names: [A-Za-z0-9._-], not starting with '.'
  std::vector<std::string> input;     ///< a session directory or session.json, or recording file(s)
  std::string session;                ///< session file of recording files ("" = detect the rests)
  std::optional<SimulationSpec> simulate;  ///< instead of input: a simulated unit (truth known)
  std::string previous;               ///< its previous calibration (strapcal-calibration JSON), "" = none
  CalibrateOptions options;
  std::string reader_settings = "{}"; ///< reader settings (settings.hpp) over the input's defaults
  std::string prior_file;             ///< factory values (LoadPrior), "" = the session's nominal values
  std::string prior_json;             ///< or inline (a prior's JSON text), "" = none
  BatchLimits limits;
  /// "thermal": the inputs are the sessions of one thermal calibration (CalibrateThermal); nullopt = none.
  std::optional<ThermalOptions> thermal;
  std::string fingerprint;            ///< of everything above but the limits: a changed unit is done again
};

/// A batch manifest (format "strapcal-batch", version 1).
struct Manifest {
  std::string source;                 ///< the file, for messages
  std::vector<BatchUnit> units;
};
/// Reads a manifest; relative paths in it are taken from its directory.
/// Throws UsageError naming the file, the unit and the key for anything wrong
/// in it (unknown keys, bad words, duplicate serials, a unit with no input):
/// nothing runs then. Files it names are not opened here; a unit whose files
/// cannot be read fails alone when it runs.
Manifest LoadManifest(const std::string& file);
/// The same on the text of a manifest; `base_dir` for its relative paths.
Manifest ManifestFromJsonText(const std::string& text, const std::string& file, const std::string& base_dir);

/// The verdict of a unit.
enum class UnitVerdict {
  kPass,   ///< calibrated (converged) and within every limit given
  kFail,   ///< calibrated outside a limit, or the calibration stopped (status not converged)
  kError,  ///< the input could not be used (a file, the session, the options): the message says why
};
const char* ToString(UnitVerdict v);  ///< "pass", "fail", "error"

/// What one unit gave. `metrics` hold the figures of BatchMetricNames(), NaN
/// where they do not apply (no previous calibration, a triad not calibrated,
/// no truth).
struct BatchUnitResult {
  std::string serial;
  UnitVerdict verdict = UnitVerdict::kError;
  CalibrationStatus status = CalibrationStatus::kFailed;  ///< of the calibration (kFailed for an error)
  std::string message;                ///< why it is not a pass ("" for a pass)
  std::vector<std::string> failed_checks;  ///< e.g. "gyro_bias_degph_y = 0.071 > 0.05"
  std::vector<std::string> notes;     ///< e.g. limits that could not be checked
  std::string method, source;
  std::string result_file;            ///< its result or failure record ("" without an output directory)
  double seconds = 0;                 ///< time to calibrate it (s); of the first run when skipped
  bool skipped = false;               ///< done by an earlier run and not calibrated again
  std::vector<double> metrics;        ///< in BatchMetricNames() order
  std::string result_json;            ///< the result (or failure record) JSON, when BatchOptions::keep_results
  double Metric(const std::string& name) const;  ///< NaN when unknown
};

/// Names of the summary's figures per unit, in column order: per axis x, y, z,
/// gyro_sf_change_ppm, accel_sf_change_ppm, gyro_bias_degph, accel_bias_ug,
/// gyro_bias_change_degph, accel_bias_change_ug; gyro_chi2_p, accel_chi2_p;
/// for simulated units the errors against truth: gyro_sf_error_ppm,
/// gyro_sf_error_sigma, gyro_bias_error_degph, gyro_bias_error_sigma and the
/// accelerometers' (accel_..._ug).
const std::vector<std::string>& BatchMetricNames();

/// The checks of `limits` on a unit's figures: fills failed_checks, notes and
/// the verdict (kPass/kFail) of a unit whose status is set.
void JudgeUnit(const BatchLimits& limits, BatchUnitResult* u);

/// Progress of a run, for a progress bar.
struct BatchProgress {
  std::size_t done = 0;     ///< units finished, skipped included
  std::size_t total = 0;
  std::size_t skipped = 0;  ///< done by an earlier run
  std::size_t failed = 0;   ///< fail or error so far
  double elapsed_s = 0;     ///< since the run started (s)
};

struct BatchOptions {
  /// Where the results go (created if needed): units/SERIAL.json (result) or
  /// units/SERIAL.failure.json, units/SERIAL.unit.json (the unit's row: marks
  /// it done), summary.csv, summary.json. "" = nothing written (in memory).
  std::string out_dir;
  int jobs = 0;                 ///< worker threads; 0 = every core (std::thread::hardware_concurrency)
  bool retry_failed = false;    ///< calibrate again the units done whose verdict was not a pass
  bool keep_results = false;    ///< keep each unit's result JSON in BatchUnitResult::result_json
  /// Called after each unit (from worker threads, one call at a time).
  std::function<void(const BatchProgress&)> progress;
  std::string Validate() const;  ///< empty when valid
};

/// The summary of a run.
struct BatchSummary {
  std::string manifest;                  ///< its source
  std::vector<BatchUnitResult> units;    ///< in manifest order
  std::size_t passed = 0, failed = 0, errors = 0, skipped = 0;
  double seconds = 0;                    ///< wall time of this run (s)
  std::size_t calibrated = 0;            ///< units calibrated by this run (not skipped)
  int jobs = 0;                          ///< worker threads used
  /// One row per unit: serial, verdict, status, the figures, failed checks,
  /// seconds, result file, message (docs/batch.md).
  std::string ToCsv() const;
  /// Format "strapcal-batch-summary", version 1: counts, and per unit what the
  /// CSV holds (figures under "metrics"); for simulated units the Monte Carlo
  /// view (per figure of truth error: mean and rms of error in sigma).
  std::string ToJson() const;
  /// For a terminal: counts, speed, and the units that did not pass.
  std::string Table() const;
};

/// Calibrates one unit (never throws for the unit's own input: an error is
/// its verdict). `keep_json` keeps the result or failure JSON in the result.
BatchUnitResult CalibrateUnit(const BatchUnit& unit, bool keep_json = false);

/// Calibrates every unit of the manifest on `jobs` threads and writes the
/// results and the summary (when out_dir is given). Units done by an earlier
/// run into the same out_dir (same fingerprint) are skipped, their rows read
/// back and judged against the current limits. Throws UsageError for invalid
/// options, Error when out_dir cannot be written.
BatchSummary RunBatch(const Manifest& manifest, const BatchOptions& options);

}  // namespace strapcal
