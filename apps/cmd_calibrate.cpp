// strapcal calibrate: argument parsing and printing around Calibrate() (calibrate.hpp).
#include <filesystem>
#include <tuple>
#include <fmt/format.h>

#include "commands.hpp"
#include "recording_options.hpp"
#include "unused_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/error.hpp"
#include "strapcal/parameter_check.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/thermal.hpp"

namespace strapcal::cli {
namespace {

struct Args {
  std::vector<std::string> inputs;
  std::string session, method, sensor = "auto", model, prior, out, failure_out, accel_calibration;
  std::string gyro_method = "auto", gyro_bias = "rest-interpolated", procedure;
  std::string position_noise = "correlated";
  double turn_heading_sd_deg = 0.1;
  double placement_error_deg = 0.0;
  std::optional<double> gravity, latitude, height;
  double trim_s = 2.0;
  int max_iterations = 0;
  bool force = false, accept_weak_design = false, keep_unconverged = false, quiet = false, brief = false;
  ReaderArgs reader;
  StaticDetectorOptions det;
  SystematicOptions sys;  // --method systematic
  std::string sys_samples = "rates", sys_frame = "accelerometers";
  std::string trace_out;  // --trace: state 1-sigma against time (CSV)
  // --thermal (thermal.hpp): several sessions at different temperatures.
  bool thermal = false, thermal_rate_term = false;
  std::string thermal_bias_order = "auto", thermal_scale_factor_order = "auto";
  std::optional<double> thermal_reference_c;
  double thermal_margin_c = 5.0;
  int thermal_group_positions = 0;
  std::string temperature_column = kTemperatureColumn;
  std::vector<std::string> max_sigma;  // --max-sigma TERM=VALUE (sigma_target.hpp)
};

// --method systematic: each flag's value against its range and unit (exit 2
// naming the flag), before the library checks the options themselves.
void CheckSystematicFlags(const Args& a) {
  struct Range {
    const char* flag;
    double v, lo, hi;
    bool lo_open;
    const char* unit;
  };
  const Range ranges[] = {{"--zupt-interval-s", a.sys.zupt_interval_s, 0, 60, true, "s"},
                          {"--rest-trim-s", a.sys.trim_s, 0, 60, false, "s"},
                          {"--min-rest-s", a.sys.min_rest_s, 0, 600, false, "s"},
                          {"--max-passes", static_cast<double>(a.sys.max_passes), 1, 100, false, "1"},
                          {"--zupt-noise-mps", a.sys.zupt_noise_mps, 0, 1, false, "m/s"},
                          {"--max-sigma-ratio", a.sys.max_sigma_ratio, 0, 1, true, "1"},
                          {"--prior-gyro-bias-sd-degph", a.sys.gyro_bias_sd_degph, 0, 1e5, true, "deg/h"},
                          {"--prior-gyro-scale-factor-sd-ppm", a.sys.gyro_scale_factor_sd_ppm, 0, 1e5, true, "ppm"},
                          {"--prior-gyro-misalignment-sd-arcsec", a.sys.gyro_misalignment_sd_arcsec, 0, 1e4, true, "arcsec"},
                          {"--prior-accel-bias-sd-ug", a.sys.accel_bias_sd_ug, 0, 1e6, true, "ug"},
                          {"--prior-accel-scale-factor-sd-ppm", a.sys.accel_scale_factor_sd_ppm, 0, 1e5, true, "ppm"},
                          {"--prior-accel-misalignment-sd-arcsec", a.sys.accel_misalignment_sd_arcsec, 0, 1e4, true, "arcsec"},
                          {"--prior-lever-arm-sd-mm", a.sys.lever_arm_sd_mm, 0, 1e4, true, "mm"}};
  for (const Range& r : ranges)
    if (!(r.lo_open ? r.v > r.lo : r.v >= r.lo) || !(r.v <= r.hi))
      throw UsageError(fmt::format("invalid option: {} = {} ({}); expected {} {:g} and at most {:g}", r.flag, r.v,
                                   r.unit, r.lo_open ? "more than" : "at least", r.lo, r.hi));
}

CalibrateOptions Options(const Args& a) {
  CalibrateOptions o;
  const bool session = !a.session.empty() || IsSessionInput(a.inputs);
  if (a.method.empty() && a.procedure.empty() && session)
    throw UsageError("a session needs --method (norm-iterative, norm-lm, tilt-aided, rate, known-attitude, "
                     "six-position, pos24, systematic)");
  if (!a.method.empty()) o.method = ParseMethod(a.method);
  // A recording alone, with neither: the procedure it holds decides (--procedure auto); an
  // explicit --method without --procedure keeps the detected-rests path of before.
  const std::string procedure = a.procedure.empty() && a.method.empty() ? "auto" : a.procedure;
  if (!procedure.empty()) {
    if (session)
      throw UsageError("--procedure is for recordings without a session; a session's windows say what was recorded "
                       "(drop --procedure, or drop the session)");
    o.procedure = ParseRecordedProcedure(procedure);
  }
  o.turn_heading_sd_deg = a.turn_heading_sd_deg;
  o.placement_error_deg = a.placement_error_deg;
  o.gyro_in_radps = a.reader.gyro_unit && ParseValueUnit(*a.reader.gyro_unit) != ValueUnit::kCounts;
  o.sensor = ParseSensorChoice(a.sensor);
  o.model = a.model;
  o.gyro_method = ParseGyroMethod(a.gyro_method);
  o.gyro_bias = ParseGyroBiasMode(a.gyro_bias);
  o.position_noise = ParsePositionNoise(a.position_noise);
  o.trim_s = a.trim_s;
  o.max_iterations = a.max_iterations;
  o.accept_weak_design = a.accept_weak_design;
  o.gravity_mps2 = a.gravity;
  o.latitude_deg = a.latitude;
  o.height_m = a.height;
  o.detector = a.det;
  if (o.method == Method::kSystematic) {
    CheckSystematicFlags(a);
    o.systematic = a.sys;
    o.systematic.samples = ParseSampleOutput(a.sys_samples);
    o.systematic.frame = ParseSystematicFrame(a.sys_frame);
  }
  if (!a.accel_calibration.empty()) {
    const CalibrationResult prev = LoadCalibration(a.accel_calibration);
    o.accel_calibration = UsableTriad(prev, Sensor::kAccel, a.accel_calibration, "--accel-calibration");
  }
  for (const auto& m : a.max_sigma) o.max_sigma.push_back(ParseSigmaTarget(m));
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  return o;
}

CalibrationResult Run(const Args& a, const CalibrateOptions& o) {
  const Prior prior = a.prior.empty() ? Prior{} : LoadPrior(a.prior);
  ReaderOverride reader;
  if (a.reader.Given()) reader = [&a](const ReaderOptions& base) { return a.reader.Resolve(base); };
  return CalibrateInput(a.inputs, a.session, o, prior, reader);
}

// The failure record of `calibrate --report-failure`: what was asked, the error, and the
// session's positions when the session is readable at all.
void WriteFailureRecord(const Args& a, const std::string& message, CalibrationStatus status,
                        const std::vector<std::string>& positions) {
  CalibrationFailure f;
  f.message = message;
  f.status = status;
  f.method = a.method;
  f.sensor = a.sensor == "auto" ? (a.method == "rate" ? "gyro" : "both") : a.sensor;
  f.source = a.session.empty() ? (a.inputs.size() == 2 ? a.inputs[0] + " + " + a.inputs[1] : a.inputs[0]) : a.session;
  f.positions = positions;
  const std::string session = !a.session.empty() ? a.session : IsSessionInput(a.inputs) ? a.inputs[0] : "";
  if (!session.empty()) try {
      const Session s = LoadSession(session);
      if (f.positions.empty())
        for (const auto& p : s.positions) f.positions.push_back(p.label);
      f.site = s.site;
    } catch (const Error&) {
      // The session itself is what failed: the message says so.
    }
  WriteFileAtomic(a.failure_out, ToJson(f));
  fmt::print(stderr, "strapcal calibrate: failure record: {}\n", a.failure_out);
}

// calibrate --thermal: each input calibrated as one session, then the thermal fit (thermal.hpp).
void RunThermal(const Args& a, const CLI::App& cmd) {
  if (!a.session.empty()) throw UsageError("--session goes with one recording; --thermal takes session directories");
  Args one = a;
  one.inputs = {a.inputs.at(0)};
  const CalibrateOptions o = Options(one);
  const bool own = IsSessionInput(one.inputs);
  RefuseUnusedCalibrateOptions(cmd, o, own ? one.inputs[0] : "", own);
  ThermalOptions t;
  auto order = [](const std::string& w) { return w == "auto" ? -1 : std::stoi(w); };
  t.bias_order = order(a.thermal_bias_order);
  t.scale_factor_order = order(a.thermal_scale_factor_order);
  t.gyro_rate_term = a.thermal_rate_term;
  t.reference_c = a.thermal_reference_c;
  t.extrapolation_margin_c = a.thermal_margin_c;
  t.temperature_column = a.temperature_column;
  t.group_positions = a.thermal_group_positions;
  if (t.group_positions > 0 && !(a.inputs.size() == 1 && own))
    throw UsageError("--thermal-group-positions groups the rests of one session on a ramp; with several inputs each "
                     "input is one temperature");
  if (const std::string e = t.Validate(); !e.empty()) throw UsageError(e);
  OutputSet outs(a.force);
  for (const auto& in : a.inputs) {
    if (IsSessionInput({in}))
      DeclareSessionInputs(outs, in);
    else
      DeclareInputs(outs, {in});
  }
  outs.Input(a.prior, "--prior");
  outs.Output(a.out, "--out");
  const Prior prior = a.prior.empty() ? Prior{} : LoadPrior(a.prior);
  ReaderOverride reader;
  if (a.reader.Given()) reader = [&a](const ReaderOptions& base) { return a.reader.Resolve(base); };
  const ThermalResult r = CalibrateThermal(a.inputs, o, t, prior, reader);
  if (!r.converged()) throw Error(r.message);
  WriteFileAtomic(a.out, ToJson(r));
  outs.Commit();
  for (const auto& w : r.warnings) fmt::print(stderr, "warning: {}\n", w);
  if (a.quiet) return;
  fmt::print("{}", r.BriefReport());
  if (!a.brief) fmt::print("\n{}", r.FullReport());
  fmt::print("result: {}\n", a.out);
}

}  // namespace

void AddCalibrate(CLI::App& app) {
  auto* cmd = app.add_subcommand("calibrate", "Calibrate gyros and accelerometers from a session or from recording files");
  auto a = std::make_shared<Args>();
  cmd->add_option("input", a->inputs,
                  "Session directory (holding session.json and its recording, read as strapcal's imu.csv unless reader "
                  "flags say otherwise) or session.json; or recording file(s): one table, or the imu_tk pair (accel "
                  "file, gyro file)")
      ->required();
  cmd->add_option("--session", a->session,
                  "The positions and rotations of the recording(s) given (session.json, docs/session.md): no detection");
  cmd->add_option("--method,-m", a->method,
                  "norm-iterative, norm-lm, tilt-aided, rate, known-attitude, six-position, pos24, systematic; required with a "
                  "session. A recording without --method is calibrated by --procedure auto; with --method and no "
                  "--procedure, by the method on its detected rests (default norm-lm where a procedure uses a norm "
                  "method)");
  cmd->add_option("--procedure", a->procedure,
                  "Recordings without a session (default auto when --method is not given): auto (recognised from the "
                  "rests and motions), ferraris (six faces and "
                  "a whole turn about each axis), multi-pose (imu_tk), six-rest (the paper's six FOG rests); the "
                  "procedure decides the methods and the result says which")
      ->check(CLI::IsMember({"auto", "ferraris", "multi-pose", "six-rest"}));
  cmd->add_option("--turn-heading-sd", a->turn_heading_sd_deg,
                  "Ferraris: 1-sigma of how far a whole turn ends from its start about the vertical (deg)")
      ->capture_default_str();
  cmd->add_option("--placement-error-deg", a->placement_error_deg,
                  "Table methods (known-attitude, six-position, pos24, rate): 1-sigma of each angle of the table's "
                  "placement (pointing) error per position (deg); the reported 1-sigma then include it")
      ->capture_default_str();
  cmd->add_option("--sensor,-s", a->sensor, "gyro, accel or both (default: both; rate: gyro)")
      ->check(CLI::IsMember({"auto", "gyro", "accel", "both"}));
  cmd->add_option("--model", a->model,
                  "Norm methods: m6, m9, m12q (default m6 on a session). Known attitude: bias-scale, "
                  "misalignment, second-order. auto (the default for recordings without a session): the richest "
                  "model the rests identify (Fisher information); the result names what was left out and what to "
                  "record to get it");
  cmd->add_option("--prior", a->prior,
                  "Factory parameters (JSON like truth.json, \"gyro\" and/or \"accel\"); default: the session's nominal values");
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of the session's or normal gravity");
  cmd->add_option("--latitude", a->latitude, "Geodetic latitude (deg), for normal gravity and Earth rate's direction");
  cmd->add_option("--height", a->height, "Height above the ellipsoid (m), with --latitude");
  cmd->add_option("--accel-calibration", a->accel_calibration,
                  "An accelerometer calibration (result JSON) for tilt-aided's vertical or rotation integration's "
                  "gravity directions, instead of calibrating the accelerometers in this run");
  cmd->add_option("--trim", a->trim_s, "Time dropped at each end of a session's static window (s)")->capture_default_str();
  cmd->add_option("--max-iterations", a->max_iterations, "Iteration limit of the norm methods (0: 50 iterative, 300 LM; at most 100000)")
      ->check(CLI::Range(0, 100000));
  cmd->add_option("--gyro-method", a->gyro_method,
                  "auto (the method on session windows, rotation-integration on detected rests), method, "
                  "rotation-integration, none")
      ->capture_default_str();
  cmd->add_option("--gyro-bias", a->gyro_bias,
                  "Rotation integration: gyro bias during each motion: rest-interpolated (between the rests before and "
                  "after), rest-mean (all rests), fit (refined, 12 parameters)")
      ->capture_default_str();
  cmd->add_option("--position-noise", a->position_noise,
                  "Noise of the position means: correlated (across positions, the noise fitted to the rests, each "
                  "term the prior's where the rests do not determine it; generalized least squares, docs/theory.md "
                  "§15), prior (the prior's noise figures only), rests (the rests' fit only) or independent (each its "
                  "standard error)")
      ->capture_default_str();
  cmd->add_flag("--accept-weak-design", a->accept_weak_design,
                "Solve a singular or weak design anyway (with a warning) instead of refusing it");
  cmd->add_flag("--keep-unconverged", a->keep_unconverged,
                "Write the last iterate when a method does not converge (with a warning) instead of failing");
  cmd->add_option("--max-sigma", a->max_sigma,
                  "TERM=VALUE: the largest 1-sigma accepted for a term, else exit 1 naming the rests too short and "
                  "the dwell they need; TERM accel_scale_ppm, accel_bias_ug, accel_misalignment_arcsec, "
                  "gyro_scale_ppm, gyro_bias_degph, gyro_misalignment_arcsec (default: the widest factory tolerance, "
                  "3 %, 100 mg, 10 deg/s, 2 deg; docs/sigma_target.md); repeat it, or separate terms by commas")
      ->allow_extra_args(false)
      ->delimiter(',');
  cmd->add_flag("--force", a->force, "Overwrite existing output files");
  cmd->add_flag("--brief", a->brief, "Print the one-line summary only");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_option("--out,-o", a->out, "Result file (strapcal-calibration JSON)")->required();
  cmd->add_option("--report-failure", a->failure_out,
                  "When the calibration fails, write this failure record (JSON) for strapcal report; "
                  "the exit code stays that of the error");
  cmd->add_option("--samples", a->sys_samples,
                  "Method systematic: what the recording holds: rates (instantaneous outputs, counts) or increments "
                  "(their integral over each sample interval, counts*s; strapcal's imu.csv then names its columns "
                  "dtheta_x..dv_z)")
      ->check(CLI::IsMember({"rates", "increments"}))
      ->capture_default_str();
  cmd->add_option("--frame", a->sys_frame,
                  "Method systematic: the triad that defines the body frame (its misalignment is lower triangular): "
                  "accelerometers or gyros")
      ->check(CLI::IsMember({"accelerometers", "gyros"}))
      ->capture_default_str();
  cmd->add_flag("--second-order", a->sys.second_order, "Method systematic: also estimate the accelerometer second-order terms K2");
  cmd->add_flag("--lever-arms", a->sys.lever_arms,
                "Method systematic: also estimate the inner lever arms (size effect): the places of accelerometers x "
                "and y relative to z (6 terms, mm); they need turns about two body axes or more");
  cmd->add_option("--prior-lever-arm-sd-mm", a->sys.lever_arm_sd_mm,
                  "Method systematic: prior 1-sigma of each lever-arm component about 0 (mm, more than 0, at most 1e4)")
      ->capture_default_str();
  cmd->add_option("--trace", a->trace_out,
                  "Method systematic: write each term's 1-sigma against time to this CSV file (t in s, each term in "
                  "its engineering unit, named in the header)");
  cmd->add_option("--zupt-interval-s", a->sys.zupt_interval_s,
                  "Method systematic: zero-velocity updates at rest every this long, and the longest covariance step "
                  "(s, more than 0, at most 60)")
      ->capture_default_str();
  cmd->add_option("--rest-trim-s", a->sys.trim_s,
                  "Method systematic: time dropped at each end of a rest before its updates (s, 0 to 60)")
      ->capture_default_str();
  cmd->add_option("--min-rest-s", a->sys.min_rest_s,
                  "Method systematic: rests shorter than this after trimming are not used (s, 0 to 600)")
      ->capture_default_str();
  cmd->add_option("--max-passes", a->sys.max_passes,
                  "Method systematic: passes of the filter over the whole sequence (1 to 100)")
      ->capture_default_str();
  cmd->add_option("--zupt-noise-mps", a->sys.zupt_noise_mps,
                  "Method systematic: zero-velocity measurement noise (m/s, 0 to 1; 0: from the accelerometer "
                  "quantization of the prior)")
      ->capture_default_str();
  cmd->add_option("--max-sigma-ratio", a->sys.max_sigma_ratio,
                  "Method systematic: a term whose 1-sigma after the first pass is above this fraction of its prior "
                  "1-sigma is not determined by the sequence, and the calibration is refused naming it (1, more than "
                  "0, at most 1; 1 accepts terms that stay at the prior)")
      ->capture_default_str();
  // The prior 1-sigma of each term about --prior (or the session's nominal values): loose, so that the data decide.
  const std::tuple<const char*, double*, const char*> prior_sds[] = {
      {"--prior-gyro-bias-sd-degph", &a->sys.gyro_bias_sd_degph, "gyro bias (deg/h, more than 0, at most 1e5)"},
      {"--prior-gyro-scale-factor-sd-ppm", &a->sys.gyro_scale_factor_sd_ppm, "gyro scale factor (ppm, more than 0, at most 1e5)"},
      {"--prior-gyro-misalignment-sd-arcsec", &a->sys.gyro_misalignment_sd_arcsec,
       "gyro misalignment (arcsec, more than 0, at most 1e4)"},
      {"--prior-accel-bias-sd-ug", &a->sys.accel_bias_sd_ug, "accelerometer bias (ug, more than 0, at most 1e6)"},
      {"--prior-accel-scale-factor-sd-ppm", &a->sys.accel_scale_factor_sd_ppm,
       "accelerometer scale factor (ppm, more than 0, at most 1e5)"},
      {"--prior-accel-misalignment-sd-arcsec", &a->sys.accel_misalignment_sd_arcsec,
       "accelerometer misalignment (arcsec, more than 0, at most 1e4)"}};
  for (const auto& [flag, value, what] : prior_sds)
    cmd->add_option(flag, *value, fmt::format("Method systematic: prior 1-sigma of the {}", what))->capture_default_str();
  AddReaderOptions(cmd, &a->reader);
  AddDetectorOptions(cmd, &a->det);
  cmd->add_flag("--thermal", a->thermal,
                "Thermal calibration (docs/thermal.md): each input is one session at its own temperature (its temp_c "
                "column), or one session on a ramp whose rests are calibrated in groups; bias and scale factor "
                "fitted as polynomials in temperature across them");
  cmd->add_option("--thermal-bias-order", a->thermal_bias_order, "--thermal: order of the bias in temperature (auto, 0, 1, 2)")
      ->check(CLI::IsMember({"auto", "0", "1", "2"}))
      ->capture_default_str();
  cmd->add_option("--thermal-scale-factor-order", a->thermal_scale_factor_order,
                  "--thermal: order of the scale factor in temperature (auto, 0, 1, 2)")
      ->check(CLI::IsMember({"auto", "0", "1", "2"}))
      ->capture_default_str();
  cmd->add_flag("--thermal-rate-term", a->thermal_rate_term,
                "--thermal: a gyro bias term in dT/dt (counts per deg C/s); needs sessions at different temperature rates");
  cmd->add_option("--thermal-reference-c", a->thermal_reference_c,
                  "--thermal: reference temperature T0 (deg C); default the sessions' mean, rounded");
  cmd->add_option("--thermal-margin-c", a->thermal_margin_c,
                  "--thermal: how far beyond the calibrated range apply may go (deg C), written to the file")
      ->capture_default_str();
  cmd->add_option("--temperature-column", a->temperature_column, "--thermal: the temperature column (deg C)")
      ->capture_default_str();
  cmd->add_option("--thermal-group-positions", a->thermal_group_positions,
                  "--thermal with one session on a ramp: positions per group, each group calibrated at its "
                  "temperature (0: one pass of the procedure, from the repeating labels)")
      ->capture_default_str();
  cmd->callback([a, cmd] {
    for (const auto& in : a->inputs) CheckInputPath(in, PathKind::kFileOrDirectory, "a session directory or a recording file");
    RefuseGiven(*cmd, !a->thermal,
                {"--thermal-bias-order", "--thermal-scale-factor-order", "--thermal-rate-term", "--thermal-reference-c",
                 "--thermal-margin-c", "--temperature-column", "--thermal-group-positions"},
                "it sets the thermal calibration; add --thermal");
    if (a->thermal) return RunThermal(*a, *cmd);
    const CalibrateOptions o = Options(*a);
    OutputSet outs(a->force);
    const bool own = a->session.empty() && IsSessionInput(a->inputs);
    RefuseUnusedCalibrateOptions(*cmd, o, own ? a->inputs[0] : a->session, own);
    if (IsSessionInput(a->inputs))
      DeclareSessionInputs(outs, a->inputs[0]);
    else
      DeclareInputs(outs, a->inputs);
    DeclareSessionInputs(outs, a->session);
    outs.Input(a->prior, "--prior");
    outs.Input(a->accel_calibration, "--accel-calibration");
    outs.Output(a->out, "--out");
    outs.Output(a->failure_out, "--report-failure");
    outs.Output(a->trace_out, "--trace");
    if (!a->session.empty() && IsSessionInput(a->inputs) && IsDirectory(a->inputs[0]))
      throw UsageError("--session FILE goes with recording files; " + a->inputs[0] +
                       " is a session directory (calibrate it without --session)");
    CalibrationResult r;
    try {
      r = Run(*a, o);
    } catch (const Error& e) {
      if (!a->failure_out.empty()) {
        WriteFailureRecord(*a, e.what(), CalibrationStatus::kFailed, {});
        outs.Commit();
      }
      throw;
    }
    const bool kept = a->keep_unconverged && r.status == CalibrationStatus::kNoConvergence;
    if (r.status != CalibrationStatus::kConverged && !kept) {
      if (!a->failure_out.empty()) {
        WriteFailureRecord(*a, r.message, r.status, r.positions);
        outs.Commit();
      }
      throw Error(r.message);
    }
    if (kept) r.warnings.push_back("kept unconverged: " + r.message);
    WriteFileAtomic(a->out, ToJson(r));
    if (!a->trace_out.empty()) {
      if (!r.state_trace) throw Error("--trace: the result holds no state trace");  // only systematic has one
      WriteFileAtomic(a->trace_out, StateTraceToCsv(*r.state_trace));
    }
    outs.Commit();
    for (const auto& t : {r.gyro, r.accel})
      if (t)
        for (const auto& w : t->warnings) fmt::print(stderr, "warning: {} {}\n", ToString(t->sensor), w);
    for (const auto& w : r.warnings) fmt::print(stderr, "warning: {}\n", w);
    if (a->quiet) return;
    fmt::print("{}", r.BriefReport());
    if (!a->brief) fmt::print("\n{}", r.FullReport());
    fmt::print("result: {}\n", a->out);
  });
}

}  // namespace strapcal::cli
