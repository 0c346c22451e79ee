#pragma once
// Command-line options of every subcommand that reads recordings (allan, detect,
// calibrate, apply, report), parsed in this one place: the reader's flags and
// the static detector's.
#include <CLI/CLI.hpp>
#include <optional>
#include <string>

#include "strapcal/reader.hpp"
#include "strapcal/static_detector.hpp"

namespace strapcal::cli {

/// Reader flags as typed; each one given replaces that field of a command's base
/// options (the general defaults, or a preset such as a session's imu.csv).
struct ReaderArgs {
  std::optional<std::string> format, delimiter, header, columns, time_unit, gyro_unit, accel_unit, comment;
  std::optional<double> gyro_scale, accel_scale, rate;
  bool skip_bad_lines = false;

  bool Given() const {
    return format || delimiter || header || columns || time_unit || gyro_unit || accel_unit || comment || gyro_scale ||
           accel_scale || rate || skip_bad_lines;
  }

  ReaderOptions Resolve(ReaderOptions o) const {
    if (format) o.format = ParseRecordingFormat(*format);
    if (delimiter) o.delimiter = ParseDelimiter(*delimiter);
    if (header) o.header = *header == "auto" ? std::nullopt : std::optional<bool>(*header == "yes");
    if (columns) o.SetColumns(*columns);
    if (time_unit) o.time_unit = ParseTimeUnit(*time_unit);
    if (gyro_unit) o.gyro_unit = ParseValueUnit(*gyro_unit);
    if (accel_unit) o.accel_unit = ParseValueUnit(*accel_unit);
    if (gyro_scale) o.gyro_scale = *gyro_scale;
    if (accel_scale) o.accel_scale = *accel_scale;
    if (comment) o.comment_chars = *comment;
    if (rate) o.rate_hz = *rate;
    if (skip_bad_lines) o.skip_bad_lines = true;
    if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
    return o;
  }
};

/// Registers the reader flags; `base` gives the defaults shown in --help.
inline void AddReaderOptions(CLI::App* cmd, ReaderArgs* a, const ReaderOptions& base = {}) {
  cmd->add_option("--format,-f", a->format,
                  fmt::format("auto (1 file: csv, 2 files: imu_tk), csv, imu_tk (accel file, gyro file); default {}",
                              ToString(base.format)));
  cmd->add_option("--delimiter", a->delimiter,
                  fmt::format("auto, comma, semicolon, tab, whitespace; default {}", ToString(base.delimiter)));
  cmd->add_option("--header", a->header, "auto, yes, no (default auto: a name where the data have a number)")
      ->check(CLI::IsMember({"auto", "yes", "no"}));
  cmd->add_option("--columns", a->columns,
                  "Column map, e.g. t=time,gx=4,gy=5 (header names or 1-based indices); columns not mapped are not read");
  cmd->add_option("--time-unit", a->time_unit,
                  fmt::format("s, ms, us, ns, samples (a sample counter, with --rate); default {}", ToString(base.time_unit)));
  cmd->add_option("--rate", a->rate,
                  "Sample rate (Hz): a recording without a time column gets t = index / rate; with --time-unit "
                  "samples, t = counter / rate");
  cmd->add_option("--gyro-unit", a->gyro_unit,
                  fmt::format("{}; default {}", UnitWords(true), ToString(base.gyro_unit)));
  cmd->add_option("--accel-unit", a->accel_unit,
                  fmt::format("{}; default {}", UnitWords(false), ToString(base.accel_unit)));
  cmd->add_option("--gyro-scale", a->gyro_scale, "Multiplies gyro values before the unit conversion (default 1)");
  cmd->add_option("--accel-scale", a->accel_scale, "Multiplies accel values before the unit conversion (default 1)");
  cmd->add_option("--comment", a->comment, "Characters that start a comment line (default #%)");
  cmd->add_flag("--skip-bad-lines", a->skip_bad_lines, "Skip and count bad lines instead of failing (a warning says how many)");
}

inline void AddDetectorOptions(CLI::App* cmd, StaticDetectorOptions* o) {
  cmd->add_option("--init", o->init_s, "Initial rest period that sets the variance level (s)")->capture_default_str();
  cmd->add_option("--window", o->window_samples, "Variance window (samples, odd)")->capture_default_str();
  cmd->add_option("--multipliers", o->multipliers, "Thresholds tried, times the initial variance")->delimiter(',');
  cmd->add_option("--min-duration", o->min_duration_s, "Shortest static interval kept (s)")->capture_default_str();
  cmd->add_option("--edge-trim", o->trim_s, "Time dropped at each end of a static interval (s)")->capture_default_str();
  cmd->add_option("--min-intervals", o->min_intervals, "Fewest static intervals accepted")
      ->check(WholeNumber(1'000'000))
      ->capture_default_str();
}

}  // namespace strapcal::cli
