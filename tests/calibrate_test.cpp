// Tests of the calibration workflow (calibrate.hpp) through its public header
// alone (the only strapcal header included): simulated sessions (written by `strapcal simulate`) calibrated in the
// library give the CLI's numbers and recover truth within their sigma;
// statuses and messages for what a front end must tell its user.
#include "strapcal/calibrate.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "test_util.hpp"

namespace strapcal {
namespace {

namespace fs = std::filesystem;

// A simulated session shared by the tests of this file (one per procedure and IMU).
std::string Simulated(const std::string& procedure, const std::string& imu, const std::string& extra = "") {
  // Made by this process (test_util.hpp FreshSession), never one left by an earlier run.
  const std::string dir = test::FreshSession("calibrate_" + procedure + "_" + imu,
                                             "-p " + procedure + " -i " + imu + " --dwell 60 --rate 20 -q --force " + extra);
  EXPECT_TRUE(fs::exists(dir + "/session.json")) << dir;
  return dir;
}

CalibrateOptions Norm(Method m) {
  CalibrateOptions o;
  o.method = m;
  return o;
}

void ExpectWithinSigma(const TriadCalibration& c, const TriadModel& truth, double nsig, const std::string& what) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(c.scale_factor(i) - truth.scale_factor(i)), nsig * c.scale_factor_sd(i)) << what << " K " << i;
    EXPECT_LT(std::abs(c.bias(i) - truth.bias(i)), nsig * c.bias_sd(i)) << what << " B " << i;
  }
}

}  // namespace

TEST(CalibrateOptions, DefaultsAreValidAndBadOnesAreNamed) {
  EXPECT_EQ(CalibrateOptions{}.Validate(), "");
  CalibrateOptions o;
  o.trim_s = -1;
  EXPECT_EQ(o.Validate(), "invalid option: trim = -1 (s); expected >= 0");
  o = {};
  o.method = Method::kNormIterative;
  o.model = "m9";
  EXPECT_EQ(o.Validate(), "method norm-iterative fits the paper's model m6 only; use norm-lm for m9 or m12q");
  o = {};
  o.model = "m7";
  EXPECT_EQ(o.Validate(), "unknown norm model \"m7\"; expected m6, m9 or m12q");
  o = {};
  o.method = Method::kRate;
  o.sensor = SensorChoice::kAccel;
  EXPECT_EQ(o.Validate(), "method rate calibrates gyros only; use --sensor gyro, or pos24/known-attitude for accelerometers");
  o = {};
  o.gravity_mps2 = -9.8;
  EXPECT_EQ(o.Validate(), "invalid option: gravity = -9.8 (m/s^2); expected > 0");
}

TEST(CalibrateEnums, ToStringAndParseAreInverse) {
  for (Method m : AllMethods()) EXPECT_EQ(ParseMethod(ToString(m)), m);
  for (SensorChoice s : {SensorChoice::kAuto, SensorChoice::kGyro, SensorChoice::kAccel, SensorChoice::kBoth})
    EXPECT_EQ(ParseSensorChoice(ToString(s)), s);
  for (GyroMethod g : {GyroMethod::kAuto, GyroMethod::kMethod, GyroMethod::kRotationIntegration, GyroMethod::kNone})
    EXPECT_EQ(ParseGyroMethod(ToString(g)), g);
  for (int k = 0; k < 6; ++k) {
    const auto s = static_cast<CalibrationStatus>(k);
    EXPECT_EQ(ParseCalibrationStatus(ToString(s)), s);
  }
  EXPECT_THROW(ParseMethod("magic"), UsageError);
  try {
    ParseMethod("magic");
  } catch (const UsageError& e) {
    EXPECT_STREQ(e.what(), "unknown method \"magic\"; expected one of norm-iterative, norm-lm, tilt-aided, rate, "
                           "known-attitude, six-position, pos24, systematic");
  }
}

TEST(Calibrate, ASimulatedSessionGivesTheCliNumbersAndTruthWithinItsSigma) {
  const std::string dir = Simulated("cube24", "paper-fog");
  const CalibrationResult lib = CalibrateSession(dir, Norm(Method::kNormLM));
  ASSERT_EQ(lib.status, CalibrationStatus::kConverged) << lib.message;
  // The same through a Session and a Recording, as the Python module and the page pass them.
  const Session s = LoadSession(dir);
  const Recording rec = ReadRecording(SessionRecordingFiles(dir, s), SessionReaderOptions(s));
  CalibrationResult parts = Calibrate(s, rec, Norm(Method::kNormLM));
  parts.source = dir;
  EXPECT_EQ(ToJson(parts), ToJson(lib));
  // The CLI writes the same JSON, to the last bit.
  const std::string out = test::TempDir("calibrate_lib") + "/r.json";
  const auto r = test::RunCli("calibrate " + dir + " --method norm-lm -q --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::stringstream cli;
  cli << std::ifstream(out).rdbuf();
  EXPECT_EQ(cli.str(), ToJson(lib));
  // Against truth: the session's bias (turn-on plus the mean drift), within 3.5 sigma.
  const ImuModel truth = LoadTruthForComparison(dir + "/truth.json");
  ExpectWithinSigma(*lib.accel, truth.accel, 3.5, "accel");
  ExpectWithinSigma(*lib.gyro, truth.gyro, 3.5, "gyro");
  EXPECT_EQ(lib.positions.size(), 24u);
}

TEST(Calibrate, AMemsRecordingWithoutSessionFindsItsRestsAndIntegratesTheGyros) {
  const std::string dir = Simulated("paper24", "mems", "--placement-error-deg 1");
  const Session s = LoadSession(dir);
  const Recording rec = ReadRecording(SessionRecordingFiles(dir, s), SessionReaderOptions(s));
  CalibrateOptions o;
  o.gravity_mps2 = s.site->gravity_mps2;
  const CalibrationResult r = Calibrate(rec, o);
  ASSERT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
  EXPECT_EQ(r.positions.size(), 24u);
  EXPECT_EQ(r.accel->model, "m12q");  // --model auto: paper24's tilted rests identify the quadratic terms
  EXPECT_EQ(r.gyro->model, "rotation-integration");
  // The norm sees the accelerometers in their triangular convention; its scale factors against truth's.
  const TriadModel acc = TriangularEquivalent(LoadTruthForComparison(dir + "/truth.json").accel);
  for (int i = 0; i < 3; ++i)
    EXPECT_LT(std::abs(r.accel->scale_factor(i) - acc.scale_factor(i)), 4 * r.accel->scale_factor_sd(i)) << i;
  const TriadModel gyro = LoadTruthForComparison(dir + "/truth.json").gyro;
  for (int i = 0; i < 3; ++i)
    EXPECT_LT(std::abs(r.gyro->scale_factor(i) / gyro.scale_factor(i) - 1), 5e-3) << i;  // rotation integration: 0.5 %
}

TEST(Calibrate, AWeakDesignIsRefusedWithTheFlagThatSolvesItAnyway) {
  // The paper's Table 3 cannot separate the gyro scale factors at Earth rate (dilutions ~35).
  const std::string dir = Simulated("paper-table3", "paper-fog");
  CalibrateOptions o = Norm(Method::kNormLM);
  o.sensor = SensorChoice::kGyro;
  const CalibrationResult r = CalibrateSession(dir, o);
  EXPECT_EQ(r.status, CalibrationStatus::kRefusedWeakDesign);
  EXPECT_NE(r.message.find("norm-lm: weak gyro design"), std::string::npos) << r.message;
  EXPECT_NE(r.message.find("Use --accept-weak-design to solve anyway."), std::string::npos) << r.message;
  ASSERT_TRUE(r.gyro);
  EXPECT_GT(r.gyro->dilution.maxCoeff(), 10.0);  // what was refused, for the front end to show
  o.accept_weak_design = true;
  const CalibrationResult f = CalibrateSession(dir, o);
  EXPECT_EQ(f.status, CalibrationStatus::kConverged) << f.message;
  ASSERT_FALSE(f.gyro->warnings.empty());
  EXPECT_EQ(f.gyro->warnings[0].rfind("accepted weak design: norm-lm: weak gyro design", 0), 0u);
}

TEST(Calibrate, NoConvergenceKeepsTheLastIterateAndNamesTheFlagThatWritesIt) {
  const std::string dir = Simulated("best6", "paper-fog");
  CalibrateOptions o = Norm(Method::kNormIterative);
  o.max_iterations = 1;
  const CalibrationResult r = CalibrateSession(dir, o);
  EXPECT_EQ(r.status, CalibrationStatus::kNoConvergence);
  EXPECT_NE(r.message.find("norm-iterative: no convergence: NO_CONVERGENCE (1 iterations"), std::string::npos);
  EXPECT_NE(r.message.find("; --keep-unconverged writes the unconverged estimate"), std::string::npos) << r.message;
  ASSERT_TRUE(r.accel);
  EXPECT_EQ(r.accel->iterations, 1);
}

TEST(Calibrate, APriorWithAWrongSignFailsTheSignCheck) {
  const std::string dir = Simulated("best6", "paper-fog");
  Prior p;
  p.accel = LoadSession(dir).nominal->accel;
  p.accel->scale_factor(0) *= -1;
  CalibrateOptions o = Norm(Method::kNormLM);
  o.sensor = SensorChoice::kAccel;
  const CalibrationResult r = CalibrateSession(dir, o, p);
  EXPECT_EQ(r.status, CalibrationStatus::kFailedCheck);
  EXPECT_EQ(r.message.rfind("accel scale factor sign: axis x (slope -1", 0), 0u) << r.message;
}

TEST(Calibrate, AMethodThatNeedsAttitudesRefusesASessionWithout) {
  const std::string dir = Simulated("best6", "paper-fog");
  Session s = LoadSession(dir);
  for (auto& p : s.positions) p.c_b_n.reset();
  const Recording rec = ReadRecording(SessionRecordingFiles(dir, s), SessionReaderOptions(s));
  CalibrateOptions o;
  o.method = Method::kKnownAttitude;
  try {
    Calibrate(s, rec, o);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()), dir + "/session.json: position \"ENU\" has no orientation; method known-attitude "
                                           "needs the commanded orientation of every position (docs/session.md), "
                                           "norm methods do not");
  }
  // A norm method needs none, and gives the same as with them (the sign check aside).
  const CalibrationResult with = CalibrateSession(dir, Norm(Method::kNormLM));
  const CalibrationResult without = Calibrate(s, rec, Norm(Method::kNormLM));
  ASSERT_EQ(without.status, CalibrationStatus::kConverged) << without.message;
  EXPECT_EQ(with.accel->scale_factor, without.accel->scale_factor);
}

TEST(Calibrate, ASessionWithoutSiteNeedsTheGravity) {
  const std::string dir = Simulated("best6", "paper-fog");
  Session s = LoadSession(dir);
  const Site site = *s.site;
  s.site.reset();
  const Recording rec = ReadRecording(SessionRecordingFiles(dir, s), SessionReaderOptions(s));
  CalibrateOptions o = Norm(Method::kNormLM);
  try {
    Calibrate(s, rec, o);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_STREQ(e.what(), "this session needs the local gravity: give --gravity G (m/s^2) or --latitude DEG [--height "
                           "M] for normal gravity, or a site in the session");
  }
  o.latitude_deg = site.latitude_deg;
  o.height_m = site.height_m;
  const CalibrationResult r = Calibrate(s, rec, o);
  EXPECT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
  EXPECT_DOUBLE_EQ(r.site.gravity_mps2, site.gravity_mps2);
}

TEST(Calibrate, SampleWindowsGiveTheSameMeansAsTheirTimes) {
  const std::string dir = Simulated("best6", "paper-fog");
  Session s = LoadSession(dir);
  const Recording rec = ReadRecording(SessionRecordingFiles(dir, s), SessionReaderOptions(s));
  // Windows of whole samples, given once as indices and once as the times ResolveWindows gives them.
  Session in_samples = s, in_s = s;
  for (auto& p : in_samples.positions) {
    p.start_sample = rec.LowerIndex(p.start_s);
    p.end_sample = rec.LowerIndex(p.end_s);
  }
  in_s = in_samples;
  ResolveWindows(&in_s, rec);
  for (auto& p : in_s.positions) p.start_sample = p.end_sample = std::nullopt;
  const CalibrationResult a = Calibrate(in_s, rec, Norm(Method::kNormLM));
  const CalibrationResult b = Calibrate(in_samples, rec, Norm(Method::kNormLM));
  ASSERT_EQ(b.status, CalibrationStatus::kConverged) << b.message;
  EXPECT_EQ(a.accel->bias, b.accel->bias);
  EXPECT_EQ(a.gyro->scale_factor, b.gyro->scale_factor);
}

TEST(Calibrate, ARecordingBuiltInMemoryIsChecked) {
  Recording rec;
  rec.t = {0, 0.01, 0.01};
  rec.gyro.assign(3, Eigen::Vector3d::Zero());
  rec.accel.assign(3, Eigen::Vector3d::Zero());
  CalibrateOptions o;
  o.gravity_mps2 = 9.8;
  try {
    Calibrate(rec, o);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "recording: sample 2: time 0.01 s does not increase (previous sample at 0.01 s)");
  }
}

}  // namespace strapcal
