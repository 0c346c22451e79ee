// strapcal apply: writes the calibrated recording t,gx,gy,gz,ax,ay,az (s, rad/s, m/s^2), streaming.
#include <fmt/format.h>

#include <optional>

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
    std::string samples = "rates";
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--calibration,-c", a->calibration, "Calibration result (strapcal-calibration JSON)")->required();
  cmd->add_option("recording", a->files, "Recording file(s): one table, or the imu_tk pair (accel file, gyro file)")
      ->required();
  AddReaderOptions(cmd, &a->reader);
  cmd->add_option("--out,-o", a->out, "Calibrated CSV")->required();
  cmd->add_option("--samples", a->samples,
                  "What the recording holds: rates (outputs at t, counts) or increments (their integral over the "
                  "sample interval ending at t, counts*s; columns dtheta_x..dv_z unless --columns maps others). "
                  "Increments give calibrated increments t,dtheta_x..dv_z (s, rad, m/s)")
      ->check(CLI::IsMember({"rates", "increments"}))
      ->capture_default_str();
  cmd->add_flag("--force", a->force, "Overwrite an existing output");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_option("--allow-extrapolation-c", a->allow_extrapolation_c,
                  "A calibration with thermal terms: go this far beyond its calibrated temperature range (deg C) "
                  "instead of the margin the file states");
  cmd->add_option("--temperature-column", a->temperature_column,
                  "A calibration with thermal terms: the recording's temperature column (deg C)")
      ->capture_default_str();
  cmd->callback([a, cmd] {
    ReaderOptions ro = a->reader.Resolve(ReaderOptions{});
    const bool increments = a->samples == "increments";
    if (increments) {  // strapcal's imu.csv of increments names its columns dtheta_x..dv_z
      constexpr const char* kIncrementNames[] = {"dtheta_x", "dtheta_y", "dtheta_z", "dv_x", "dv_y", "dv_z"};
      for (std::size_t c = 1; c < 7; ++c)
        if (ro.columns[c].empty() || ro.columns[c] == kChannelNames[c]) ro.columns[c] = kIncrementNames[c - 1];
    }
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
    std::optional<RecordingReader> opened;
    try {
      opened.emplace(a->files, ro);
    } catch (const Error& e) {
      // strapcal's imu.csv of increments, read as rates: say how to read it.
      const std::string m = e.what();
      if (increments || m.find("dtheta_x") == std::string::npos) throw;
      throw Error(m + "; or, for these increments (dtheta_x..dv_z, counts*s), give --samples increments", e.code());
    }
    RecordingReader& reader = *opened;
    AtomicFile out(a->out, true);
    std::string buf;
    buf.reserve(1 << 20);
    if (increments)
      buf += !cal.gyro   ? "t,dtheta_x_raw,dtheta_y_raw,dtheta_z_raw,dv_x,dv_y,dv_z\n"
             : !cal.accel ? "t,dtheta_x,dtheta_y,dtheta_z,dv_x_raw,dv_y_raw,dv_z_raw\n"
                          : "t,dtheta_x,dtheta_y,dtheta_z,dv_x,dv_y,dv_z\n";
    else
      buf += !cal.gyro ? "t,gx_raw,gy_raw,gz_raw,ax,ay,az\n" : !cal.accel ? "t,gx,gy,gz,ax_raw,ay_raw,az_raw\n"
                       : "t,gx,gy,gz,ax,ay,az\n";
    Sample s;
    std::size_t k = 0;
    // Increments: sample k is the integral over (t_{k-1}, t_k] (counts*s); its mean
    // output over the interval is y / dt (counts), the first sample's interval that
    // of the second. The calibration maps mean outputs to mean inputs (exactly for
    // K, B, E; to first order in the interval for K2 and g-sensitivity).
    Sample pending;  // the second sample, read to know the first one's interval
    bool have_pending = false, started = false;
    double t_prev = 0, dt_pending = 0;
    auto next = [&](Sample* o, double* dt) {
      if (!increments) {
        *dt = 1.0;
        return reader.Next(o);
      }
      if (!started) {
        started = true;
        if (!reader.Next(o)) return false;
        if (!reader.Next(&pending))
          throw Error(fmt::format("{}: one increment (t = {} s): its interval is not known; --samples increments "
                                  "needs two samples or more",
                                  reader.source(), o->t));
        have_pending = true;
        dt_pending = *dt = pending.t - o->t;
        t_prev = pending.t;
      } else if (have_pending) {
        have_pending = false;
        *o = pending;
        *dt = dt_pending;
      } else {
        if (!reader.Next(o)) return false;
        *dt = o->t - t_prev;
        t_prev = o->t;
      }
      if (!(*dt > 0))
        throw Error(fmt::format("{}: t = {} s does not follow the sample before; increments need increasing times "
                                "(the interval of each is the time since the one before)",
                                reader.source(), o->t));
      return true;
    };
    double dt = 1.0;
    while (next(&s, &dt)) {
      if (increments) {  // mean outputs over the interval (counts)
        s.gyro /= dt;
        s.accel /= dt;
      }
      if (corrector) {
        if (k >= temps.temp_c.size())
          throw Error(fmt::format("{}: more samples than temperatures ({})", reader.source(), temps.temp_c.size()));
        corrector->Correct(temps.t_s[k], temps.temp_c[k], &s.gyro, &s.accel);
        ++k;
      }
      Eigen::Vector3d w, f;
      ApplyCalibration(gyro, accel, s.gyro, s.accel, &w, &f);
      if (increments) {
        w *= dt;
        f *= dt;
      }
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
