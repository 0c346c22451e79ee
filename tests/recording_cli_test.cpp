// Tool-level tests of `strapcal calibrate RECORDING...` and `strapcal apply`,
// including every bad-input case that imu_tk mishandles (exit code, one clear
// message, no output file; or with --skip-bad-lines a correct result and a warning).
#include <gtest/gtest.h>

#include <cmath>
#include <fmt/format.h>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "strapcal/calibration_result.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

const std::string kXsensAcc = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_acc.mat";
const std::string kXsensGyro = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_gyro.mat";
constexpr const char* kCalib = "calibrate {} {} --method norm-lm --model m9 --gravity 9.81744 --init 50 --out {}";

std::vector<std::string> Lines(const std::string& f) {
  std::ifstream in(f);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}
std::string Save(const std::string& path, const std::vector<std::string>& lines) {
  std::ofstream out(path);
  for (const auto& l : lines) out << l << '\n';
  return path;
}
// Replaces field `field` (0-based) of 1-based line `line` by "nan".
void PutNan(std::vector<std::string>* lines, std::size_t line, int field) {
  std::istringstream in((*lines)[line - 1]);
  std::vector<std::string> f;
  for (std::string w; in >> w;) f.push_back(w);
  f[static_cast<std::size_t>(field)] = "nan";
  (*lines)[line - 1] = fmt::format("   {}", fmt::join(f, "   "));
}

struct Case {
  test::CliResult r;
  bool out_exists = false;
};
Case RunCal(const std::string& dir, const std::string& acc, const std::string& gyro, const std::string& extra = "") {
  const std::string out = dir + "/result.json";
  std::filesystem::remove(out);
  Case c;
  c.r = test::RunCli(fmt::format(fmt::runtime(kCalib), acc, gyro, out) + " " + extra);
  c.out_exists = std::filesystem::exists(out);
  return c;
}
// One line on stderr, "strapcal calibrate: " + message.
void ExpectOneError(const Case& c, const std::string& needle) {
  EXPECT_EQ(c.r.exit_code, 1) << c.r.err;
  EXPECT_FALSE(c.out_exists);
  EXPECT_EQ(std::count(c.r.err.begin(), c.r.err.end(), '\n'), 1) << c.r.err;
  EXPECT_EQ(c.r.err.rfind("strapcal calibrate: ", 0), 0u) << c.r.err;
  EXPECT_NE(c.r.err.find(needle), std::string::npos) << c.r.err;
}

double AccelBiasX(const std::string& json_file) {
  const CalibrationResult r = LoadCalibration(json_file);
  return r.accel->bias(0);
}

TEST(CalibrateRecording, CalibratesTheXsensPairEndToEnd) {
  const std::string d = test::TempDir("calrec_ok");
  const Case c = RunCal(d, kXsensAcc, kXsensGyro);
  ASSERT_EQ(c.r.exit_code, 0) << c.r.err;
  ASSERT_TRUE(c.out_exists);
  const CalibrationResult r = LoadCalibration(d + "/result.json");
  ASSERT_TRUE(r.accel && r.gyro);
  EXPECT_EQ(r.gyro->model, "rotation-integration");
  EXPECT_EQ(r.accel->model, "m9");
  EXPECT_NEAR(r.accel->bias(0), 33124.2, 5);  // imu_tk: 33124.2 33275.2 32364.4
  EXPECT_NEAR(r.accel->bias(2), 32364.4, 5);
  // imu_tk: 32777.1 32459.8 32511.8 from the initial 50 s only; strapcal reports the mean over all
  // rests, and the MEMS bias drifts by a few counts over the 8.5 min.
  EXPECT_NEAR(r.gyro->bias(0), 32777.1, 10);
  EXPECT_EQ(r.gyro->covariance.rows(), 12);
}

TEST(CalibrateRecording, NeedsGravityOrLatitude) {
  const std::string d = test::TempDir("calrec_g");
  const auto r = test::RunCli(fmt::format("calibrate {} {} --method norm-lm --out {}/r.json", kXsensAcc, kXsensGyro, d));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.err.find("needs the local gravity"), std::string::npos) << r.err;
}

// --- bad input that imu_tk mishandles ----------------------------------------

TEST(BadInput, EmptyFileIsAClearError) {
  const std::string d = test::TempDir("bad_empty");
  Save(d + "/acc.mat", {});
  ExpectOneError(RunCal(d, d + "/acc.mat", kXsensGyro), "acc.mat: empty file");
}

TEST(BadInput, MissingFileIsAClearError) {
  const std::string d = test::TempDir("bad_missing");
  ExpectOneError(RunCal(d, d + "/nope.mat", kXsensGyro), "nope.mat: cannot open the file: No such file or directory");
}

std::vector<std::string> Garbage(std::vector<std::string> l) {
  for (std::size_t i = 5000; i < l.size(); i += 5000) l[i] = "this is not data";
  l[20001] = "   1.2345e+02   3.3e+04";  // a 2-number line
  l.insert(l.begin(), "timestamp ax ay az");
  return l;
}

TEST(BadInput, GarbageLinesFailByDefaultAtTheirLine) {
  const std::string d = test::TempDir("bad_garbage");
  const std::string acc = Save(d + "/acc.mat", Garbage(Lines(kXsensAcc)));
  ExpectOneError(RunCal(d, acc, kXsensGyro), "acc.mat:5002:1: column 1 (t, s): expected a number, found \"this\"");
}

TEST(BadInput, GarbageLinesAreSkippedWithTheFlagAndGiveTheCleanResult) {
  const std::string d = test::TempDir("bad_garbage_skip");
  const std::string acc = Save(d + "/acc.mat", Garbage(Lines(kXsensAcc)));
  const Case c = RunCal(d, acc, kXsensGyro, "--skip-bad-lines");
  ASSERT_EQ(c.r.exit_code, 0) << c.r.err;
  EXPECT_NE(c.r.err.find("warning: 51164 samples; 22 bad lines skipped"), std::string::npos) << c.r.err;
  EXPECT_NE(c.r.err.find("bad lines skipped"), std::string::npos) << c.r.err;
  const std::string clean = test::TempDir("bad_garbage_clean");
  ASSERT_EQ(RunCal(clean, kXsensAcc, kXsensGyro).r.exit_code, 0);
  // The dropped samples (one of 5000, in motion or at rest) move the bias by far less than its noise.
  EXPECT_NEAR(AccelBiasX(d + "/result.json"), AccelBiasX(clean + "/result.json"), 0.5);
}

TEST(BadInput, CommaSeparatedDataGivenAsWhitespaceIsAClearError) {
  const std::string d = test::TempDir("bad_comma");
  std::vector<std::string> a = Lines(kXsensAcc), g = Lines(kXsensGyro);
  for (auto* v : {&a, &g})
    for (auto& l : *v) {
      std::istringstream in(l);
      std::vector<std::string> f;
      for (std::string w; in >> w;) f.push_back(w);
      l = fmt::format("{}", fmt::join(f, ","));
    }
  const Case c = RunCal(d, Save(d + "/acc.mat", a), Save(d + "/gyro.mat", g), "--format imu_tk");
  ExpectOneError(c, "(comma-separated data: use --delimiter comma)");
}

struct NanCase {
  const char* name;
  bool gyro_file;
  std::size_t line;
  int field;
};
const NanCase kNans[] = {{"initial-interval", false, 1000, 1},
                         {"first-100-of-interval", false, 11749, 1},
                         {"later-in-interval", false, 12000, 2},
                         {"gyro-during-motion", true, 5300, 3},
                         {"interval-start-search", false, 11700, 1}};

TEST(BadInput, NanAtEveryPlaceOfTheTableFailsByDefaultWithItsLine) {
  for (const NanCase& n : kNans) {
    const std::string d = test::TempDir(std::string("bad_nan_") + n.name);
    std::vector<std::string> l = Lines(n.gyro_file ? kXsensGyro : kXsensAcc);
    PutNan(&l, n.line, n.field);
    const std::string f = Save(d + (n.gyro_file ? "/gyro.mat" : "/acc.mat"), l);
    const Case c = n.gyro_file ? RunCal(d, kXsensAcc, f) : RunCal(d, f, kXsensGyro);
    ExpectOneError(c, fmt::format("{}:{}:", f, n.line));
    EXPECT_NE(c.r.err.find("expected a finite number, found \"nan\""), std::string::npos) << n.name << c.r.err;
  }
}

TEST(BadInput, NanIsSkippedWithTheFlagAndTheResultStaysCorrect) {
  const std::string clean = test::TempDir("bad_nan_clean");
  ASSERT_EQ(RunCal(clean, kXsensAcc, kXsensGyro).r.exit_code, 0);
  const CalibrationResult ref = LoadCalibration(clean + "/result.json");
  for (const NanCase& n : kNans) {
    const std::string d = test::TempDir(std::string("bad_nan_skip_") + n.name);
    std::vector<std::string> l = Lines(n.gyro_file ? kXsensGyro : kXsensAcc);
    PutNan(&l, n.line, n.field);
    const std::string f = Save(d + (n.gyro_file ? "/gyro.mat" : "/acc.mat"), l);
    const Case c = n.gyro_file ? RunCal(d, kXsensAcc, f, "--skip-bad-lines") : RunCal(d, f, kXsensGyro, "--skip-bad-lines");
    ASSERT_EQ(c.r.exit_code, 0) << n.name << c.r.err;
    EXPECT_NE(c.r.err.find("2 bad lines skipped"), std::string::npos) << n.name << c.r.err;  // the line and its partner
    const CalibrationResult r = LoadCalibration(d + "/result.json");
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(r.accel->bias(i), ref.accel->bias(i), 0.5) << n.name;
      EXPECT_NEAR(r.gyro->scale_factor(i), ref.gyro->scale_factor(i), 0.005 * std::abs(ref.gyro->scale_factor(i))) << n.name;
    }
  }
}

// A session directory read with --skip-bad-lines says what it skipped, as a
// recording file does: the skipped lines are never dropped silently.
TEST(BadInput, ASessionDirectoryWithABadLineSkippedSaysSo) {
  const std::string sim = test::FreshSession("bad_session_line", "--procedure six-rest --imu nav-fog --seed 3");
  ASSERT_TRUE(std::filesystem::is_directory(sim)) << sim;
  const std::string d = test::TempDir("bad_session_line_copy");
  std::filesystem::copy(sim, d + "/s", std::filesystem::copy_options::recursive);
  std::vector<std::string> l = Lines(d + "/s/imu.csv");
  ASSERT_GT(l.size(), 50001u);
  l[50000] = "not,a,number,line,at,all,here";
  Save(d + "/s/imu.csv", l);
  const test::CliResult bad = test::RunCli("calibrate " + d + "/s --method norm-lm --out " + d + "/r0.json");
  EXPECT_EQ(bad.exit_code, 1) << bad.err;
  EXPECT_NE(bad.err.find("imu.csv:50001:1:"), std::string::npos) << bad.err;
  const test::CliResult r =
      test::RunCli("calibrate " + d + "/s --method norm-lm --skip-bad-lines --out " + d + "/r.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("1 bad lines skipped (first: "), std::string::npos) << r.err;
}

TEST(BadInput, OnlyTwoStaticIntervalsIsAClearError) {
  const std::string d = test::TempDir("bad_two");
  std::vector<std::string> a = Lines(kXsensAcc), g = Lines(kXsensGyro);
  a.resize(6600);  // first 66 s
  g.resize(6600);
  const Case c = RunCal(d, Save(d + "/acc.mat", a), Save(d + "/gyro.mat", g));
  EXPECT_EQ(c.r.exit_code, 1) << c.r.err;
  EXPECT_FALSE(c.out_exists);
  // One line of advice true for what was found, then at most one line per threshold.
  EXPECT_EQ(c.r.err.rfind("strapcal calibrate: static detection failed: found at most 2 static intervals, fewer than "
                          "the 12 needed (--min-intervals)", 0), 0u) << c.r.err;
  EXPECT_LE(std::count(c.r.err.begin(), c.r.err.end(), '\n'), 1 + 9) << c.r.err;
  EXPECT_EQ(c.r.err.find("record more poses (at least"), std::string::npos) << c.r.err;
}

TEST(BadInput, GyroFileShorterThanAccelFileIsAClearError) {
  const std::string d = test::TempDir("bad_short");
  std::vector<std::string> g = Lines(kXsensGyro);
  g.resize(25000);  // cut at ~250 s
  const std::string gf = Save(d + "/gyro.mat", g);
  ExpectOneError(RunCal(d, kXsensAcc, gf), gf + ":25000: the gyro file ends here");
}

// --- a recording of another layout, read with flags only ---------------------

// Story (issue 11): a MEMS recording with a sample counter instead of time and a text column of
// section names could not be read without editing the file. Here one is written from a simulated
// imu.csv: counter, section, gyros in deg/s and accelerometers in m/s^2 (through the nominal scale).
TEST(ReaderFlags, ASampleCounterATextColumnDegPerSecondAndMetresPerSecondSquaredAreReadWithFlagsOnly) {
  const std::string d = test::TempDir("flags_only");
  ASSERT_EQ(test::RunCli("simulate -p paper24 -i mems --dwell 40 --rate 50 --placement-error-deg 1 -q --out " + d + "/s")
                .exit_code, 0);
  const auto session = nlohmann::json::parse(std::ifstream(d + "/s/session.json"));
  Eigen::Vector3d kg, ka;
  for (int i = 0; i < 3; ++i) {
    kg(i) = session["nominal"]["gyro"]["scale_factor"][i].get<double>() * units::kDeg;  // counts per deg/s
    ka(i) = session["nominal"]["accel"]["scale_factor"][i].get<double>();               // counts per m/s^2
  }
  const std::vector<std::string> in = Lines(d + "/s/imu.csv");
  std::vector<std::string> out = {"counter,section,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z"};
  for (std::size_t k = 1; k < in.size(); ++k) {
    std::vector<double> v;
    std::stringstream ls(in[k]);
    for (std::string x; std::getline(ls, x, ',');) v.push_back(std::stod(x));
    out.push_back(fmt::format("{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g}", 7000 + k - 1,
                              k < 2000 ? "initial rest" : "poses", v[1] / kg(0), v[2] / kg(1), v[3] / kg(2), v[4] / ka(0),
                              v[5] / ka(1), v[6] / ka(2)));
  }
  const std::string f = Save(d + "/log.csv", out);
  const std::string flags = "--columns t=counter --time-unit samples --rate 50 --gyro-unit deg/s --accel-unit m/s^2";
  auto r = test::RunCli("detect " + f + " " + flags + " -q --out " + d + "/a.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::RunCli("detect " + d + "/s/imu.csv -q --out " + d + "/b.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto a = nlohmann::json::parse(std::ifstream(d + "/a.json"))["intervals"];
  const auto b = nlohmann::json::parse(std::ifstream(d + "/b.json"))["intervals"];
  ASSERT_EQ(a.size(), 24u);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    // t = (counter - 7000) / 50 + 140 s: the windows of the original, shifted by the counter's start.
    EXPECT_NEAR(a[k]["start_s"].get<double>() - 140.0, b[k]["start_s"].get<double>(), 0.021) << k;
    EXPECT_NEAR(a[k]["end_s"].get<double>() - 140.0, b[k]["end_s"].get<double>(), 0.021) << k;
  }
  // And calibrated from the flags alone: in SI, the scale factors are truth over nominal, near 1.
  r = test::RunCli("calibrate " + f + " " + flags + " -m norm-lm --latitude 43.88 --height 220 -q --out " + d + "/r.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const CalibrationResult c = LoadCalibration(d + "/r.json");
  const auto truth = nlohmann::json::parse(std::ifstream(d + "/s/truth.json"));
  for (int i = 0; i < 3; ++i) {
    const double want_a = truth["accel"]["scale_factor"][i].get<double>() / ka(i);
    EXPECT_NEAR(c.accel->scale_factor(i), want_a, 2e-3) << i;  // the m9 triangular K differs from K by < 1e-3
    const double want_g = truth["gyro"]["scale_factor"][i].get<double>() * units::kDeg / kg(i);
    EXPECT_NEAR(c.gyro->scale_factor(i), want_g, 5e-3) << i;
  }
}

// Issue 12: each procedure's recording in that layout (a sample counter and no
// time column, deg/s and m/s^2, 100 Hz), read with flags only and recognised.
// The simulated imu.csv is converted through the nominal scale, so the
// calibrated scale factors are truth over nominal, near 1.
struct FlagsOnly {
  std::string file, dir;
  Eigen::Vector3d kg, ka;  // nominal: counts per deg/s, counts per m/s^2
};
FlagsOnly WriteFlagsOnly(const std::string& name, const std::string& sim_args) {
  FlagsOnly f;
  f.dir = test::TempDir(name);
  const auto sim = test::RunCli("simulate " + sim_args + " --rate 100 -q --out " + f.dir + "/s");
  EXPECT_EQ(sim.exit_code, 0) << sim.err;
  const auto session = nlohmann::json::parse(std::ifstream(f.dir + "/s/session.json"));
  for (int i = 0; i < 3; ++i) {
    f.kg(i) = session["nominal"]["gyro"]["scale_factor"][i].get<double>() * units::kDeg;
    f.ka(i) = session["nominal"]["accel"]["scale_factor"][i].get<double>();
  }
  const std::vector<std::string> in = Lines(f.dir + "/s/imu.csv");
  std::vector<std::string> out = {"sample,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z"};
  for (std::size_t k = 1; k < in.size(); ++k) {
    std::vector<double> v;
    std::stringstream ls(in[k]);
    for (std::string x; std::getline(ls, x, ',');) v.push_back(std::stod(x));
    out.push_back(fmt::format("{},{:.10g},{:.10g},{:.10g},{:.10g},{:.10g},{:.10g}", k - 1, v[1] / f.kg(0), v[2] / f.kg(1),
                              v[3] / f.kg(2), v[4] / f.ka(0), v[5] / f.ka(1), v[6] / f.ka(2)));
  }
  f.file = Save(f.dir + "/log.csv", out);
  return f;
}
const char* kFlagsOnly = "--columns t=sample --time-unit samples --rate 100 --gyro-unit deg/s --accel-unit m/s^2";

TEST(ReaderFlags, AMultiPoseRecordingWithASampleCounterIsReadWithFlagsOnlyAndRecognised) {
  const FlagsOnly f = WriteFlagsOnly("flags_multi_pose", "-p multi-pose -i mems");
  const auto r = test::RunCli("calibrate " + f.file + " " + kFlagsOnly +
                              " --procedure auto --latitude 43.88 --height 220 -q --out " + f.dir + "/r.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(std::ifstream(f.dir + "/r.json"));
  EXPECT_EQ(j["procedure"]["name"], "multi-pose") << j["procedure"].dump();
  EXPECT_TRUE(j["procedure"]["recognized"].get<bool>());
  const CalibrationResult c = LoadCalibration(f.dir + "/r.json");
  const auto truth = nlohmann::json::parse(std::ifstream(f.dir + "/s/truth.json"));
  ASSERT_TRUE(c.accel && c.gyro);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(c.accel->scale_factor(i), truth["accel"]["scale_factor"][i].get<double>() / f.ka(i), 3e-3) << i;
    EXPECT_NEAR(c.gyro->scale_factor(i), truth["gyro"]["scale_factor"][i].get<double>() * units::kDeg / f.kg(i), 1e-2)
        << i;
  }
}

TEST(ReaderFlags, ASixRestFogRecordingWithASampleCounterIsReadWithFlagsOnlyAndRecognised) {
  const FlagsOnly f = WriteFlagsOnly("flags_six_rest", "-p six-rest -i paper-fog");
  // The norm methods take the scale factors' signs from a prior (after the conversion, all positive),
  // and each rest's sigma its flicker floor from the datasheet's noise (in SI, as the file now is).
  auto nominal = nlohmann::json::parse(std::ifstream(f.dir + "/s/session.json"))["nominal"];
  nlohmann::json pj;
  for (const char* t : {"gyro", "accel"})
    pj[t] = {{"scale_factor", {1, 1, 1}}, {"bias", {0, 0, 0}}, {"white_noise_density", nominal[t]["white_noise_density"]},
             {"bias_instability", nominal[t]["bias_instability"]}};
  const std::string prior = Save(f.dir + "/prior.json", {pj.dump()});
  const auto r = test::RunCli("calibrate " + f.file + " " + kFlagsOnly + " --procedure auto -m norm-iterative --prior " +
                              prior + " --latitude 43.88 --height 220 -q --out " + f.dir + "/r.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto j = nlohmann::json::parse(std::ifstream(f.dir + "/r.json"));
  EXPECT_EQ(j["procedure"]["name"], "six-rest") << j["procedure"].dump();
  const CalibrationResult c = LoadCalibration(f.dir + "/r.json");
  const auto truth = nlohmann::json::parse(std::ifstream(f.dir + "/s/truth.json"));
  ASSERT_TRUE(c.accel && c.gyro);
  const double k = test::SigmaBound(6);
  for (int i = 0; i < 3; ++i) {
    const double ka = truth["accel"]["scale_factor"][i].get<double>() / f.ka(i);
    EXPECT_LT(std::abs(c.accel->scale_factor(i) - ka), k * c.accel->scale_factor_sd(i)) << i;
    const double kg = truth["gyro"]["scale_factor"][i].get<double>() * units::kDeg / f.kg(i);
    EXPECT_LT(std::abs(c.gyro->scale_factor(i) - kg), k * c.gyro->scale_factor_sd(i)) << i;
  }
}

// --- apply -------------------------------------------------------------------

TEST(Apply, InvertsTheErrorModelOnSimulatedData) {
  const std::string d = test::TempDir("apply_invert");
  TriadModel gt, at;
  gt.scale_factor = Eigen::Vector3d(4770, -4760, 4780);
  gt.bias = Eigen::Vector3d(32777, 32460, 32512);
  gt.misalignment << 0, 0.006, 0.001, 0.008, 0, -0.05, 0.025, -0.0025, 0;
  at.scale_factor = Eigen::Vector3d(414.5, 412.0, 414.6);
  at.bias = Eigen::Vector3d(33124, 33275, 32364);
  at.misalignment << 0, -0.0034, -0.0089, 0, 0, -0.021, 0, 0, 0;
  Rng rng(3);
  std::vector<Eigen::Matrix<double, 7, 1>> truth;
  std::string csv = "t,gx,gy,gz,ax,ay,az\n";
  const double noise_counts = 0.01;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3d w = 3 * test::GaussianVector(rng);
    const Eigen::Vector3d f = 9 * test::GaussianVector(rng);
    Eigen::Vector3d yg = gt.Output(w, f), ya = at.Output(f, f);
    for (int i = 0; i < 3; ++i) yg(i) += noise_counts * rng.Gaussian(), ya(i) += noise_counts * rng.Gaussian();
    csv += fmt::format("{:.3f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f}\n", 0.01 * k, yg(0), yg(1), yg(2), ya(0), ya(1), ya(2));
    Eigen::Matrix<double, 7, 1> row;
    row << 0.01 * k, w, f;
    truth.push_back(row);
  }
  std::ofstream(d + "/rec.csv") << csv;
  CalibrationResult cal;
  cal.method = "truth";
  cal.site = Site::At(45, 0);
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const TriadModel& m = s == Sensor::kGyro ? gt : at;
    TriadCalibration c;
    c.sensor = s;
    c.model = "full";
    c.status = CalibrationStatus::kConverged;  // the truth, as if estimated
    c.scale_factor = m.scale_factor;
    c.bias = m.bias;
    c.misalignment = m.misalignment;
    (s == Sensor::kGyro ? cal.gyro : cal.accel) = c;
  }
  std::ofstream(d + "/cal.json") << ToJson(cal);
  const auto r = test::RunCli(fmt::format("apply --calibration {0}/cal.json {0}/rec.csv --out {0}/out.csv", d));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> out = Lines(d + "/out.csv");
  ASSERT_EQ(out.size(), truth.size() + 1);
  EXPECT_EQ(out[0], "t,gx,gy,gz,ax,ay,az");
  double worst_g = 0, worst_a = 0;
  for (std::size_t k = 0; k < truth.size(); ++k) {
    std::vector<double> v;
    std::stringstream ss(out[k + 1]);
    for (std::string x; std::getline(ss, x, ',');) v.push_back(std::stod(x));
    ASSERT_EQ(v.size(), 7u);
    EXPECT_NEAR(v[0], truth[k](0), 1e-9);
    for (int i = 0; i < 3; ++i) {
      worst_g = std::max(worst_g, std::abs(v[1 + i] - truth[k](1 + i)));
      worst_a = std::max(worst_a, std::abs(v[4 + i] - truth[k](4 + i)));
    }
  }
  // Noise 0.01 counts: 5 sigma is 1.1e-5 rad/s (gyro) and 1.3e-4 m/s^2 (accel); output rounding 1e-9 relative.
  EXPECT_LT(worst_g, 5 * noise_counts / 4760 * 1.1 + 1e-7);
  EXPECT_LT(worst_a, 5 * noise_counts / 412 * 1.1 + 1e-7);
}

TEST(Apply, WritesOneRowPerXsensSampleAndStaticNormsAreG) {
  const std::string d = test::TempDir("apply_xsens");
  ASSERT_EQ(RunCal(d, kXsensAcc, kXsensGyro).r.exit_code, 0);
  const auto r = test::RunCli(fmt::format("apply -c {0}/result.json {1} {2} --out {0}/cal.csv", d, kXsensAcc, kXsensGyro));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<std::string> out = Lines(d + "/cal.csv");
  ASSERT_EQ(out.size(), 51176u);
  // Sample 1000 is in the initial rest: |f| = g within the noise (0.008 m/s^2 per sample), |w| small.
  std::vector<double> v;
  std::stringstream ss(out[1001]);
  for (std::string x; std::getline(ss, x, ',');) v.push_back(std::stod(x));
  EXPECT_NEAR(std::hypot(v[4], v[5], v[6]), 9.81744, 0.05);
  EXPECT_LT(std::hypot(v[1], v[2], v[3]), 0.03);
}

// A result of one triad passes the other through (procedure_recognition_test.cpp); one of neither is refused.
TEST(Apply, RefusesAnExistingOutputAndACalibrationOfNeitherTriad) {
  const std::string d = test::TempDir("apply_refuse");
  std::ofstream(d + "/out.csv") << "keep";
  CalibrationResult cal;
  cal.method = "x";
  cal.site = Site::At(0, 0);
  std::ofstream(d + "/cal.json") << ToJson(cal);
  auto r = test::RunCli(fmt::format("apply -c {0}/cal.json {1} {2} --out {0}/out.csv", d, kXsensAcc, kXsensGyro));
  EXPECT_EQ(r.exit_code, 2);
  r = test::RunCli(fmt::format("apply -c {0}/cal.json {1} {2} --out {0}/new.csv", d, kXsensAcc, kXsensGyro));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("holds no calibration of either triad"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(d + "/new.csv"));
}

}  // namespace
}  // namespace strapcal
