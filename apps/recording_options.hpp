#pragma once
// Command-line options shared by the subcommands that read recordings
// (detect, calibrate RECORDING..., apply): reader format and static detector.
#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "strapcal/reader.hpp"
#include "strapcal/static_detector.hpp"

namespace strapcal::cli {

/// Reader options as typed on the command line; Resolve() turns them into ReaderOptions.
struct ReaderArgs {
  std::string format = "auto", delimiter = "auto", header = "auto", columns, time_unit = "s";
  std::string gyro_unit = "counts", accel_unit = "counts", comment = "#%";
  double gyro_scale = 1, accel_scale = 1;
  bool skip_bad_lines = false;

  ReaderOptions Resolve() const {
    ReaderOptions o;
    o.format = ParseRecordingFormat(format);
    o.delimiter = ParseDelimiter(delimiter);
    if (header == "yes") o.header = true;
    else if (header == "no") o.header = false;
    if (!columns.empty()) o.SetColumns(columns);
    o.time_unit = ParseTimeUnit(time_unit);
    o.gyro_unit = ParseValueUnit(gyro_unit);
    o.accel_unit = ParseValueUnit(accel_unit);
    o.gyro_scale = gyro_scale;
    o.accel_scale = accel_scale;
    o.comment_chars = comment;
    o.skip_bad_lines = skip_bad_lines;
    if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
    return o;
  }
};

inline void AddReaderOptions(CLI::App* cmd, ReaderArgs* a) {
  cmd->add_option("--format,-f", a->format, "auto (1 file: csv, 2 files: imu_tk), csv, imu_tk (accel file, gyro file)")
      ->capture_default_str();
  cmd->add_option("--delimiter", a->delimiter, "auto, comma, semicolon, tab, whitespace")->capture_default_str();
  cmd->add_option("--header", a->header, "auto, yes, no")->check(CLI::IsMember({"auto", "yes", "no"}))->capture_default_str();
  cmd->add_option("--columns", a->columns, "Column map, e.g. t=time,gx=4,gy=5 (header names or 1-based indices)");
  cmd->add_option("--time-unit", a->time_unit, "s, ms, us, ns")->capture_default_str();
  cmd->add_option("--gyro-unit", a->gyro_unit, "counts, rad/s, deg/s, deg/h")->capture_default_str();
  cmd->add_option("--accel-unit", a->accel_unit, "counts, m/s^2, g")->capture_default_str();
  cmd->add_option("--gyro-scale", a->gyro_scale, "Multiplies gyro values before the unit conversion")->capture_default_str();
  cmd->add_option("--accel-scale", a->accel_scale, "Multiplies accel values before the unit conversion")->capture_default_str();
  cmd->add_option("--comment", a->comment, "Characters that start a comment line")->capture_default_str();
  cmd->add_flag("--skip-bad-lines", a->skip_bad_lines, "Skip and count bad lines instead of failing (a warning says how many)");
}

inline void AddDetectorOptions(CLI::App* cmd, StaticDetectorOptions* o) {
  cmd->add_option("--init", o->init_s, "Initial rest period that sets the variance level (s)")->capture_default_str();
  cmd->add_option("--window", o->window_samples, "Variance window (samples, odd)")->capture_default_str();
  cmd->add_option("--multipliers", o->multipliers, "Thresholds tried, times the initial variance")->delimiter(',');
  cmd->add_option("--min-duration", o->min_duration_s, "Shortest static interval kept (s)")->capture_default_str();
  cmd->add_option("--edge-trim", o->trim_s, "Time dropped at each end of a static interval (s)")->capture_default_str();
  cmd->add_option("--min-intervals", o->min_intervals, "Fewest static intervals accepted")->capture_default_str();
}

}  // namespace strapcal::cli
