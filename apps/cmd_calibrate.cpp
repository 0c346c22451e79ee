// strapcal calibrate: calibrates a session (simulated or recorded with known positions).
#include <filesystem>
#include <fmt/format.h>

#include "calibrate_run.hpp"
#include "commands.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_csv.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rate_test.hpp"
#include "strapcal/session.hpp"

namespace strapcal::cli {
namespace {


const std::vector<std::string> kMethods = {"norm-iterative", "norm-lm", "tilt-aided", "rate",
                                           "known-attitude", "six-position", "pos24"};

bool Wants(const std::string& sensor, Sensor s) {
  return sensor == "both" || sensor == (s == Sensor::kGyro ? "gyro" : "accel");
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
    RateTestResult rt = RateTestCalibrate(rec, RateRunsFromSession(session), site);
    r.gyro = rt.calibration;
    return r;
  }
  if (session.positions.empty())
    throw Error(fmt::format("{}: the session lists no static positions; method {} needs them", a.dir, a.method));
  const std::vector<PositionMean> pos = AveragePositions(rec, session, a.trim_s);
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
    TriadCalibration acc = NormLM(Sensor::kAccel, pos, site.gravity_mps2, prior.accel, oa);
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

void AddCalibrate(CLI::App& app) {
  auto* cmd = app.add_subcommand("calibrate", "Calibrate gyros and accelerometers from a session");
  auto a = std::make_shared<CalibrateArgs>();
  cmd->add_option("session", a->dir, "Session directory (holding session.json and imu.csv) or session.json")->required();
  cmd->add_option("--method,-m", a->method,
                  "norm-iterative, norm-lm, tilt-aided, rate, known-attitude, six-position, pos24")->required();
  cmd->add_option("--sensor,-s", a->sensor, "gyro, accel or both (default: both; rate: gyro)")
      ->check(CLI::IsMember({"auto", "gyro", "accel", "both"}));
  cmd->add_option("--model", a->model,
                  "Norm methods: m6, m9, m12q (default m6). Known attitude: bias-scale, misalignment, second-order");
  cmd->add_option("--prior", a->prior, "Factory parameters (JSON like truth.json); default: the session's nominal values");
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of the session's");
  cmd->add_option("--trim", a->trim_s, "Time dropped at each end of a static window (s)")->capture_default_str();
  cmd->add_flag("--force", a->force, "Solve on a singular or weak design anyway (with a warning), and overwrite an existing result");
  cmd->add_flag("--brief", a->brief, "Print the one-line summary only");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_option("--out,-o", a->out, "Result file (strapcal-calibration JSON)")->required();
  cmd->callback([a] {
    if (!(a->trim_s >= 0)) throw UsageError(fmt::format("invalid option: trim = {} (s); expected >= 0", a->trim_s));
    RefuseExisting(a->out, a->force);
    const CalibrationResult r = RunCalibration(*a);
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
