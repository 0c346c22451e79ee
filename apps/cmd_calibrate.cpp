// strapcal calibrate: calibrates a session (simulated or recorded with known positions).
#include <filesystem>
#include <fmt/format.h>

#include "calibrate_run.hpp"
#include "commands.hpp"
#include "recording_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_csv.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rate_test.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/report.hpp"
#include "strapcal/rotation_integration.hpp"
#include "strapcal/session.hpp"
#include "strapcal/static_detector.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {
namespace {


const std::vector<std::string> kMethods = {"norm-iterative", "norm-lm", "tilt-aided", "rate",
                                           "known-attitude", "six-position", "pos24"};

bool Wants(const std::string& sensor, Sensor s) {
  return sensor == "both" || sensor == (s == Sensor::kGyro ? "gyro" : "accel");
}

// Options of `calibrate RECORDING...` beyond those of the session path.
struct RecordingArgs {
  std::vector<std::string> inputs;
  ReaderArgs reader;
  StaticDetectorOptions det;
  std::optional<double> latitude, height;
  std::string gyro_method = "rotation-integration";
  std::string gyro_bias = "rest-interpolated";
};

bool IsSessionInput(const std::vector<std::string>& in) {
  if (in.size() != 1) return false;
  const std::filesystem::path p(in[0]);
  return std::filesystem::is_directory(p) || p.filename() == "session.json";
}

// detect -> average intervals -> NormLM accel -> gyro method.
CalibrationResult RunRecordingCalibration(const CalibrateArgs& a, const RecordingArgs& x) {
  if (a.method != "norm-lm")
    throw UsageError(fmt::format("calibrate RECORDING... supports --method norm-lm (accelerometers by the norm, gyros by "
                                 "--gyro-method); \"{}\" needs a session directory with known positions", a.method));
  if (!a.gravity && !x.latitude)
    throw UsageError("calibrate RECORDING... needs the local gravity: give --gravity G (m/s^2) or --latitude DEG "
                     "[--height M] for normal gravity");
  if (x.gyro_method != "rotation-integration" && x.gyro_method != "none")
    throw UsageError(fmt::format("unknown gyro method \"{}\"; expected rotation-integration or none", x.gyro_method));
  NormOptions no;
  no.force = a.force;
  no.model = a.model.empty() ? NormModel::kM9 : ParseNormModel(a.model);
  if (const std::string e = no.Validate(); !e.empty()) throw UsageError(e);
  if (const std::string e = x.det.Validate(); !e.empty()) throw UsageError(e);
  const ReaderOptions ro = x.reader.Resolve();
  const Site site = Site::At(x.latitude.value_or(0.0), x.height.value_or(0.0), a.gravity);

  ReadReport rep;
  const Recording rec = ReadRecording(x.inputs, ro, &rep);
  StaticDetectorOptions det = x.det;
  det.reference = site.gravity_mps2;
  const StaticDetection d = DetectStatic(rec, det);
  std::vector<PositionMean> means;
  for (const auto& iv : d.intervals) means.push_back(iv.mean);

  CalibrationResult r;
  r.method = a.method;
  r.site = site;
  r.source = x.inputs.size() == 2 ? x.inputs[0] + " + " + x.inputs[1] : x.inputs[0];
  if (rep.skipped) r.warnings.push_back(rep.Summary());
  ImuModel prior;
  const bool have_prior = !a.prior.empty();
  if (have_prior) prior = LoadImuModel(a.prior);
  const TriadModel accel_prior = have_prior ? prior.accel : EllipsoidPrior(Sensor::kAccel, means, site.gravity_mps2);
  r.accel = NormLM(Sensor::kAccel, means, site.gravity_mps2, accel_prior, no);
  if (x.gyro_method == "rotation-integration") {
    RotationIntegrationOptions go;
    go.bias = ParseGyroBiasMode(x.gyro_bias);
    r.gyro = RotationIntegrationGyro(rec, d.intervals, *r.accel, go, have_prior ? &prior.gyro : nullptr);
  }
  return r;
}

// Wrong units (or a prior for another unit): a norm method starts from the
// prior, and with it the static accelerometer means must read about g. A factor 2 leaves room for any
// factory prior; a column in mg or in the wrong counts is far outside it.
void CheckAccelMagnitude(const std::vector<PositionMean>& pos, const TriadModel& prior, double g) {
  double sum = 0;
  for (const auto& p : pos) sum += prior.Input(p.accel).norm();
  const double mean = sum / static_cast<double>(pos.size());
  if (!(mean > 0.5 * g && mean < 2 * g))
    throw Error(fmt::format("accel: with the prior's scale factors and biases the static positions read |a| = {:.6g} m/s^2 "
                            "on average, {:.3g} times g = {:.6g} m/s^2; the accelerometer columns are in other units "
                            "than the prior's counts, or the prior (--prior, or the session's nominal values) is wrong",
                            mean, mean / g, g));
}

// Sign rule of the norm methods: a scale factor's sign comes from the prior.
// Where the session knows the commanded attitudes, a calibrated axis must read
// with them, not against them (slope of calibrated on commanded input ~ +1);
// a mirrored axis (slope ~ -1) means the prior's sign is wrong. Refused.
void CheckSigns(const TriadCalibration& c, const std::vector<PositionMean>& pos, const Site& site) {
  for (const auto& p : pos)
    if (!p.c_b_n) return;
  TriadModel m;
  m.scale_factor = c.scale_factor;
  m.bias = c.bias;
  if (c.misalignment) m.misalignment = *c.misalignment;
  const bool gyro = c.sensor == Sensor::kGyro;
  const Eigen::Vector3d ref = gyro ? site.EarthRateEnu() : site.SpecificForceEnu();
  Eigen::Vector3d num = Eigen::Vector3d::Zero(), den = Eigen::Vector3d::Zero();
  for (const auto& p : pos) {
    const Eigen::Vector3d cmd = p.c_b_n->transpose() * ref;
    const Eigen::Vector3d u = m.Input(gyro ? p.gyro : p.accel);
    num += u.cwiseProduct(cmd);
    den += cmd.cwiseAbs2();
  }
  std::string axes;
  for (int i = 0; i < 3; ++i)
    if (den(i) > 0.1 * ref.squaredNorm() && num(i) / den(i) < -0.5)
      axes += fmt::format("{}{} (slope {:.3g})", axes.empty() ? "" : ", ", "xyz"[i], num(i) / den(i));
  if (!axes.empty())
    throw Error(fmt::format("{} scale factor sign: axis {} reads against the session's commanded attitudes; a norm "
                            "method takes each sign from the prior, so the prior's sign is wrong (or the session's "
                            "attitudes are); flip it in --prior or in the session's nominal values",
                            ToString(c.sensor), axes));
}

}  // namespace

CalibrationResult RunCalibration(const CalibrateArgs& a) {
  const Session session = LoadSession(a.dir);
  Site site = session.site;
  if (a.gravity) {
    site = Site::At(site.latitude_deg, site.height_m, *a.gravity);
    site.earth_rate_radps = session.site.earth_rate_radps;
  }
  const std::string dir = std::filesystem::is_directory(a.dir) ? a.dir : std::filesystem::path(a.dir).parent_path().string();
  const Recording rec = ReadImuCsv((std::filesystem::path(dir.empty() ? "." : dir) / "imu.csv").string());
  const ImuModel prior = a.prior.empty() ? session.nominal : LoadImuModel(a.prior, session.nominal);

  std::string sensor = a.sensor;
  if (sensor == "auto") sensor = a.method == "rate" ? "gyro" : "both";
  CalibrationResult r;
  r.method = a.method;
  r.site = site;
  r.source = a.dir;

  if (a.method == "rate") {
    if (sensor != "gyro")
      throw UsageError("method rate calibrates gyros only; use --sensor gyro, or pos24/known-attitude for accelerometers");
    RateTestOptions ro;
    ro.sem_floor_counts =
        kFlickerFactor * 0.664 * prior.gyro.bias_instability.cwiseProduct(prior.gyro.scale_factor.cwiseAbs());
    RateTestResult rt = RateTestCalibrate(rec, RateRunsFromSession(session), site, ro);
    r.gyro = rt.calibration;
    return r;
  }
  if (session.positions.empty())
    throw Error(fmt::format("{}: the session lists no static positions; method {} needs them", a.dir, a.method));
  // The noise specification (datasheet bias instability) comes from the prior
  // or the session's nominal values; without one, the SEM is the data's alone.
  const std::vector<PositionMean> pos = AveragePositions(rec, session, a.trim_s, 20, &prior);
  const bool norm_method = a.method == "norm-iterative" || a.method == "norm-lm" || a.method == "tilt-aided";
  if (norm_method && (Wants(sensor, Sensor::kAccel) || a.method == "tilt-aided"))
    CheckAccelMagnitude(pos, prior.accel, site.gravity_mps2);

  if (a.method == "known-attitude" || a.method == "six-position" || a.method == "pos24") {
    if (a.method == "six-position" && pos.size() != 6)
      throw Error(fmt::format("method six-position needs a 6-position session; {} has {} (use known-attitude)", a.dir, pos.size()));
    if (a.method == "pos24" && pos.size() != 24)
      throw Error(fmt::format("method pos24 needs a 24-position session; {} has {} (use known-attitude)", a.dir, pos.size()));
    for (Sensor s : {Sensor::kAccel, Sensor::kGyro}) {
      if (!Wants(sensor, s)) continue;
      KnownAttitudeOptions o;
      o.sensor = s;
      if (!a.model.empty()) o.model = ParseKnownAttitudeModel(a.model);
      else o.model = s == Sensor::kAccel ? KnownAttitudeModel::kMisalignment : KnownAttitudeModel::kBiasScale;
      KnownAttitudeResult k = KnownAttitudeCalibrate(pos, site, o);
      (s == Sensor::kGyro ? r.gyro : r.accel) = k.calibration;
    }
    return r;
  }

  NormOptions o;
  o.force = a.force;
  o.max_iterations = a.max_iterations;
  if (!a.model.empty()) o.model = ParseNormModel(a.model);
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (a.method == "norm-iterative" || a.method == "norm-lm") {
    if (a.method == "norm-iterative" && o.model != NormModel::kM6)
      throw UsageError("method norm-iterative fits the paper's model m6 only; use norm-lm for m9 or m12q");
    for (Sensor s : {Sensor::kAccel, Sensor::kGyro}) {
      if (!Wants(sensor, s)) continue;
      const double R = s == Sensor::kGyro ? site.earth_rate_radps : site.gravity_mps2;
      TriadCalibration c = a.method == "norm-iterative" ? NormIterative(s, pos, R, prior.triad(s), o)
                                                        : NormLM(s, pos, R, prior.triad(s), o);
      CheckSigns(c, pos, site);
      (s == Sensor::kGyro ? r.gyro : r.accel) = c;
    }
    return r;
  }
  if (a.method == "tilt-aided") {
    if (sensor == "accel")
      throw UsageError("method tilt-aided calibrates gyros (with the accelerometers first); use --sensor gyro or both");
    NormOptions oa = o;
    if (o.model == NormModel::kM12q) oa.model = NormModel::kM9;  // the gyro model stays m6 or m9
    TriadCalibration acc;
    if (!a.accel_calibration.empty()) {
      const CalibrationResult prev = LoadCalibration(a.accel_calibration);
      if (!prev.accel)
        throw Error(a.accel_calibration + ": holds no accel calibration; tilt-aided needs one for the vertical");
      acc = *prev.accel;
    } else {
      try {
        acc = NormLM(Sensor::kAccel, pos, site.gravity_mps2, prior.accel, oa);
      } catch (const Error& e) {
        throw Error(std::string(e.what()) +
                    "\ntilt-aided takes the vertical from the accelerometers: calibrate them on a design that sees "
                    "them (e.g. best6 or paper24) and give that result with --accel-calibration FILE");
      }
    }
    NormOptions og = o;
    if (og.model == NormModel::kM12q) og.model = NormModel::kM9;
    CheckSigns(acc, pos, site);
    r.gyro = TiltAidedGyro(pos, acc, site, prior.gyro, og);
    CheckSigns(*r.gyro, pos, site);
    r.accel = acc;
    return r;
  }
  std::string known;
  for (const auto& m : kMethods) known += (known.empty() ? "" : ", ") + m;
  throw UsageError(fmt::format("unknown method \"{}\"; expected one of {}", a.method, known));
}

namespace {

// The failure record of `calibrate --report-failure`: what was asked, the error, and the
// session's positions when the session is readable at all.
void WriteFailureRecord(const CalibrateArgs& a, const std::string& message) {
  CalibrationFailure f;
  f.message = message;
  f.method = a.method;
  f.sensor = a.sensor == "auto" ? (a.method == "rate" ? "gyro" : "both") : a.sensor;
  f.source = a.dir;
  try {
    const Session s = LoadSession(a.dir);
    for (const auto& p : s.positions) f.positions.push_back(p.label);
    f.site = s.site;
  } catch (const Error&) {
    // The session itself is what failed: the message says so.
  }
  WriteFileAtomic(a.failure_out, ToJson(f));
  fmt::print(stderr, "strapcal calibrate: failure record: {}\n", a.failure_out);
}

}  // namespace

void AddCalibrate(CLI::App& app) {
  auto* cmd = app.add_subcommand("calibrate", "Calibrate gyros and accelerometers from a session or from recording files");
  auto a = std::make_shared<CalibrateArgs>();
  auto x = std::make_shared<RecordingArgs>();
  cmd->add_option("input", x->inputs,
                  "Session directory (holding session.json and imu.csv) or session.json; or recording file(s): one "
                  "table, or the imu_tk pair (accel file, gyro file)")
      ->required();
  cmd->add_option("--method,-m", a->method,
                  "norm-iterative, norm-lm, tilt-aided, rate, known-attitude, six-position, pos24")->required();
  cmd->add_option("--sensor,-s", a->sensor, "gyro, accel or both (default: both; rate: gyro)")
      ->check(CLI::IsMember({"auto", "gyro", "accel", "both"}));
  cmd->add_option("--model", a->model,
                  "Norm methods: m6, m9, m12q (default m6; recordings m9). Known attitude: bias-scale, misalignment, second-order");
  cmd->add_option("--prior", a->prior, "Factory parameters (JSON like truth.json); default: the session's nominal values");
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of the session's");
  cmd->add_option("--accel-calibration", a->accel_calibration,
                  "tilt-aided: an accelerometer calibration (result JSON) to take the vertical from, instead of "
                  "calibrating the accelerometers on this session");
  cmd->add_option("--trim", a->trim_s, "Time dropped at each end of a static window (s)")->capture_default_str();
  cmd->add_option("--max-iterations", a->max_iterations, "Iteration limit of the norm methods (0: 50 iterative, 300 LM)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--force", a->force, "Solve on a singular or weak design anyway (with a warning), and overwrite an existing result");
  cmd->add_flag("--brief", a->brief, "Print the one-line summary only");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_option("--out,-o", a->out, "Result file (strapcal-calibration JSON)")->required();
  cmd->add_option("--report-failure", a->failure_out,
                  "When the calibration fails, write this failure record (JSON) for strapcal report; "
                  "the exit code stays that of the error");
  // Recordings (not sessions): reader, detector, site and gyro method.
  AddReaderOptions(cmd, &x->reader);
  AddDetectorOptions(cmd, &x->det);
  cmd->add_option("--latitude", x->latitude, "Recordings: geodetic latitude for normal gravity (deg)");
  cmd->add_option("--height", x->height, "Recordings: height above the ellipsoid (m)");
  cmd->add_option("--gyro-method", x->gyro_method, "Recordings: rotation-integration (default) or none")
      ->capture_default_str();
  cmd->add_option("--gyro-bias", x->gyro_bias,
                  "Recordings: gyro bias during each motion: rest-interpolated (between the rests before and after), "
                  "rest-mean (all rests), fit (refined, 12 parameters)")
      ->capture_default_str();
  cmd->callback([a, x] {
    if (!(a->trim_s >= 0)) throw UsageError(fmt::format("invalid option: trim = {} (s); expected >= 0", a->trim_s));
    RefuseExisting(a->out, a->force);
    RefuseExisting(a->failure_out, a->force);
    for (const auto& in : x->inputs)
      if (!std::filesystem::exists(in)) throw Error(in + ": cannot open the file: No such file or directory (expected a session directory or a recording file)");
    const bool session = IsSessionInput(x->inputs);
    if (session) a->dir = x->inputs[0];
    else a->dir = x->inputs.empty() ? "" : x->inputs[0];
    CalibrationResult r;
    try {
      r = session ? RunCalibration(*a) : RunRecordingCalibration(*a, *x);
    } catch (const Error& e) {
      if (a->failure_out.empty()) throw;
      WriteFailureRecord(*a, e.what());
      throw;
    }
    WriteFileAtomic(a->out, ToJson(r));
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
