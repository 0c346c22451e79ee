// strapcal apply: writes the calibrated recording t,gx,gy,gz,ax,ay,az (s, rad/s, m/s^2), streaming.
#include <fmt/format.h>

#include "commands.hpp"
#include "recording_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/parameter_check.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/thermal.hpp"
#include "unused_options.hpp"

namespace strapcal::cli {

void AddApply(CLI::App& app) {
  auto* cmd = app.add_subcommand("apply", "Apply a calibration to a recording: t,gx,gy,gz,ax,ay,az in s, rad/s, m/s^2");
  struct Args {
    std::string calibration, out;
    std::vector<std::string> files;
    ReaderArgs reader;
    bool force = false, quiet = false;
    std::optional<double> allow_extrapolation_c;
    std::string temperature_column = kTemperatureColumn;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--calibration,-c", a->calibration, "Calibration result (strapcal-calibration JSON)")->required();
  cmd->add_option("recording", a->files, "Recording file(s): one table, or the imu_tk pair (accel file, gyro file)")
      ->required();
  AddReaderOptions(cmd, &a->reader);
  cmd->add_option("--out,-o", a->out, "Calibrated CSV")->required();
  cmd->add_flag("--force", a->force, "Overwrite an existing output");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_option("--allow-extrapolation-c", a->allow_extrapolation_c,
                  "A calibration with thermal terms: go this far beyond its calibrated temperature range (deg C) "
                  "instead of the margin the file states");
  cmd->add_option("--temperature-column", a->temperature_column,
                  "A calibration with thermal terms: the recording's temperature column (deg C)")
      ->capture_default_str();
  cmd->callback([a, cmd] {
    const ReaderOptions ro = a->reader.Resolve(ReaderOptions{});
    OutputSet outs(a->force);
    outs.Input(a->calibration, "--calibration");
    DeclareInputs(outs, a->files, "the recording");
    outs.Output(a->out, "--out");
    const CalibrationResult cal = LoadCalibration(a->calibration);
    if (!cal.gyro && !cal.accel) throw Error(fmt::format("{}: holds no calibration of either triad", a->calibration));
    // A result of one triad: the other passes through as read, and its columns say so (gx_raw ...).
    // A triad that is present must be usable (converged, valid numbers).
    const TriadCalibration* gyro = cal.gyro ? &UsableTriad(cal, Sensor::kGyro, a->calibration, "apply") : nullptr;
    const TriadCalibration* accel = cal.accel ? &UsableTriad(cal, Sensor::kAccel, a->calibration, "apply") : nullptr;
    const char* passed = !gyro ? "gyro" : !accel ? "accel" : nullptr;
    if (passed)
      fmt::print(stderr,
                 "warning: {} holds no {} calibration: the {} columns pass through as read (named {} in the "
                 "output header)\n",
                 a->calibration, passed, passed, passed[0] == 'g' ? "gx_raw,gy_raw,gz_raw" : "ax_raw,ay_raw,az_raw");
    if (gyro && gyro->g_sensitivity && !accel)
      throw Error(fmt::format("{}: the gyro calibration has a g-sensitivity (field \"gyro.g_sensitivity_radps_per_mps2\"), "
                              "which needs the calibrated specific force, but the file holds no accelerometer "
                              "calibration; calibrate both triads together",
                              a->calibration));
    // Thermal terms: each sample's temperature from its row's column, checked against the range first.
    const std::optional<ThermalModel> thermal = LoadThermalModel(a->calibration);
    RefuseGiven(*cmd, !thermal, {"--allow-extrapolation-c", "--temperature-column"},
                a->calibration + " has no thermal terms");
    // At most the whole temperature domain (-100 to 200 deg C) beyond the calibrated range.
    if (a->allow_extrapolation_c && !(*a->allow_extrapolation_c >= 0 && *a->allow_extrapolation_c <= 300))
      throw UsageError(fmt::format("invalid option: allow extrapolation = {} (deg C); expected 0 to 300",
                                   *a->allow_extrapolation_c));
    std::optional<ThermalCorrector> corrector;
    TemperatureSeries temps;
    if (thermal) {
      if (a->files.size() != 1)
        throw Error(fmt::format("{} has thermal terms, which need each sample's temperature; the imu_tk pair has no "
                                "temperature column: give one table with a {} column",
                                a->calibration, a->temperature_column));
      if (ro.skip_bad_lines)
        throw UsageError("--skip-bad-lines cannot be used with a calibration with thermal terms: each sample's "
                         "temperature is matched to it by its row");
      temps = ReadTemperatureColumn(a->files[0], ro, a->temperature_column);
      corrector.emplace(*thermal, a->allow_extrapolation_c);
      for (std::size_t k = 0; k < temps.temp_c.size(); ++k)
        if (const std::string bad = corrector->RangeProblem(temps.temp_c[k]); !bad.empty())
          throw Error(fmt::format("{}: the sample at t = {} s: {}", a->files[0], temps.t_s[k], bad));
    }
    RecordingReader reader(a->files, ro);
    AtomicFile out(a->out, true);
    std::string buf;
    buf.reserve(1 << 20);
    buf += !cal.gyro ? "t,gx_raw,gy_raw,gz_raw,ax,ay,az\n" : !cal.accel ? "t,gx,gy,gz,ax_raw,ay_raw,az_raw\n"
                     : "t,gx,gy,gz,ax,ay,az\n";
    Sample s;
    std::size_t k = 0;
    while (reader.Next(&s)) {
      if (corrector) {
        if (k >= temps.temp_c.size())
          throw Error(fmt::format("{}: more samples than temperatures ({})", reader.source(), temps.temp_c.size()));
        corrector->Correct(temps.t_s[k], temps.temp_c[k], &s.gyro, &s.accel);
        ++k;
      }
      Eigen::Vector3d w, f;
      ApplyCalibration(gyro, accel, s.gyro, s.accel, &w, &f);
      if (!w.allFinite() || !f.allFinite())
        throw Error(fmt::format("{}: the sample at t = {} s has no finite calibrated value (gyro {} {} {}, accel {} {} {}: "
                                "outside the range the calibration can be inverted over?)",
                                reader.source(), s.t, s.gyro(0), s.gyro(1), s.gyro(2), s.accel(0), s.accel(1), s.accel(2)));
      fmt::format_to(std::back_inserter(buf), "{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}\n", s.t, w(0), w(1), w(2),
                     f(0), f(1), f(2));
      if (buf.size() > (1 << 20) - 256) {
        out.Write(buf);
        buf.clear();
      }
    }
    if (reader.report().samples == 0)
      throw Error(fmt::format("{}: no valid samples{}", reader.source(),
                              reader.report().skipped ? "; " + reader.report().Summary() : ""));
    out.Write(buf);
    out.Commit();
    outs.Commit();
    if (reader.report().skipped) fmt::print(stderr, "warning: {}\n", reader.report().Summary());
    if (!a->quiet) fmt::print("{} samples calibrated: {}\n", reader.report().samples, a->out);
  });
}

}  // namespace strapcal::cli
