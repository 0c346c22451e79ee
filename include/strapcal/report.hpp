#pragma once
/// @file report.hpp
/// The HTML report of one or more calibrations: a single self-contained file
/// (no network; the uPlot charting library is inlined) with a summary and a
/// verdict, the comparison table of `strapcal compare`, and charts: convergence
/// of lambda, mu and the rms norm error per iteration (the paper's Figs. 7 and
/// 8), per-position norm residuals before and after calibration with the 1-sigma
/// noise band, the recordings over time with the static and rotation intervals
/// shaded, the estimates with 1-sigma error bars against truth (or the first
/// result), and the Allan deviation with its confidence bounds and fitted noise
/// terms. A calibration that failed is explained from its failure record.
/// See docs/report.md.
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/thermal.hpp"

namespace strapcal {

/// What goes into a report. Everything is optional except at least one result or failure.
struct ReportInput {
  std::string title = "strapcal calibration report";
  std::vector<CalibrationResult> results;
  std::vector<std::string> labels;            ///< one per result (default: its method)
  std::vector<CalibrationFailure> failures;
  std::optional<ImuModel> truth;              ///< truth.json of a simulated IMU
  std::string allan_json;                     ///< text of a `strapcal allan` output; empty: none
  std::string allan_source;                   ///< its file name, for the page
  std::vector<std::string> sessions;          ///< sessions (directory or session.json) whose recordings to plot
  CompareOptions compare;                     ///< bias repeatability between sessions (compare.hpp)
  /// The thermal terms of each result (its file's "thermal" object; nullopt: none),
  /// charted against temperature with their 1-sigma band and the sessions' points.
  std::vector<std::optional<ThermalModel>> thermal;
};

struct ReportOptions {
  /// Recordings longer than this are decimated to a min/max envelope of this many
  /// points per channel (pairs of the minimum and the maximum of each bucket).
  std::size_t max_recording_points = 4000;
  /// How to read the sessions' recordings; nullopt: each session's own
  /// (SessionReaderOptions: strapcal's imu.csv with the session's units).
  std::optional<ReaderOptions> reader;
  std::string Validate() const;  ///< empty string means valid
};

/// Statistics of a written report, for `strapcal report` and the docs.
struct ReportStats {
  std::size_t bytes = 0;          ///< size of the HTML (bytes)
  int charts = 0;                 ///< number of charts
  std::size_t recording_samples = 0, recording_points = 0;  ///< samples read, points plotted (per channel)
};

/// Renders the report as one HTML document. Loads the sessions in `in.sessions`.
/// Throws Error for unreadable sessions or an invalid allan JSON; results that
/// do not compare (different IMUs) give a page that says so instead of a table.
std::string ReportHtml(const ReportInput& in, const ReportOptions& options = {}, ReportStats* stats = nullptr);

}  // namespace strapcal
