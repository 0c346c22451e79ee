// `strapcal calibrate`, `compare` and `demo` through the CLI: exit codes,
// messages a user can act on, and no result file after a failure.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "test_util.hpp"

using strapcal::test::RunCli;
namespace fs = std::filesystem;

namespace {

// One simulated session per (procedure, imu) shared by the tests of this file.
std::string Session(const std::string& procedure, const std::string& imu = "paper-fog", const std::string& extra = "") {
  // Made by this process (test_util.hpp FreshSession), never one left by an earlier run.
  const std::string dir = strapcal::test::FreshSession(
      "cal_" + procedure + "_" + imu, "-p " + procedure + " -i " + imu + " --dwell 60 --rate 20 -q --force " + extra);
  EXPECT_TRUE(fs::exists(dir + "/imu.csv")) << dir;
  return dir;
}

std::string FirstLine(const std::string& s) { return s.substr(0, s.find('\n')); }

}  // namespace

TEST(CalibrateCli, WritesAResultWithTheFixedFieldsAndPrintsBriefAndFullReports) {
  const std::string d = Session("best6");
  const std::string out = strapcal::test::TempDir("cal_ok") + "/r.json";
  const auto r = RunCli("calibrate " + d + " --method norm-iterative --out " + out);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("norm-iterative gyro m6: 6 positions"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("CONVERGENCE"), std::string::npos);
  const auto j = nlohmann::json::parse(strapcal::ReadFile(out));
  EXPECT_EQ(j["format"], "strapcal-calibration");
  EXPECT_EQ(j["version"], 1);
  EXPECT_EQ(j["method"], "norm-iterative");
  for (const char* s : {"gyro", "accel"})
    for (const char* f : {"scale_factor", "bias", "scale_factor_sd", "bias_sd", "converged", "iterations", "trace",
                          "residuals", "chi2", "dilution"})
      EXPECT_TRUE(j[s].contains(f)) << s << "." << f;
  EXPECT_EQ(j["gyro"]["trace"].size(), j["gyro"]["iterations"].get<std::size_t>());
}

// A recording alone, without --method: --procedure auto decides; an explicit --method keeps the
// detected-rests path (no procedure object); a session still needs --method.
TEST(CalibrateCli, ARecordingWithoutMethodIsCalibratedByTheProcedureItHolds) {
  const std::string dir = strapcal::test::TempDir("cal_proc_default");
  ASSERT_EQ(RunCli("simulate -p ferraris -i mems --rate 100 -q --out " + dir + "/f").exit_code, 0);
  auto r = RunCli("calibrate " + dir + "/f/imu.csv --latitude 43.88 --height 220 -q --out " + dir + "/r.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(strapcal::ReadFile(dir + "/r.json"));
  EXPECT_EQ(j["method"], "ferraris");
  EXPECT_EQ(j["procedure"]["name"], "ferraris");
  EXPECT_TRUE(j["procedure"]["recognized"].get<bool>());
  const std::string d = Session("paper24", "mems", "--placement-error-deg 1");
  r = RunCli("calibrate " + d + "/imu.csv --method norm-lm --latitude 43.88 --height 220 -q --out " + dir + "/m.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  j = nlohmann::json::parse(strapcal::ReadFile(dir + "/m.json"));
  EXPECT_EQ(j["method"], "norm-lm");
  EXPECT_FALSE(j.contains("procedure"));
  r = RunCli("calibrate " + d + " --out " + dir + "/s.json");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: a session needs --method (norm-iterative, norm-lm, tilt-aided, rate, "
                              "known-attitude, six-position, pos24, systematic)");
  EXPECT_FALSE(fs::exists(dir + "/s.json"));
}

TEST(CalibrateCli, RefusesTooFewPositionsAndWritesNoResult) {
  const std::string dir = strapcal::test::TempDir("cal_four");
  strapcal::WriteFileAtomic(dir + "/four.json",
                            R"({"steps": [{"static": "ENU"}, {"static": "UNW"}, {"static": "NWU"}, {"static": "NUE"}]})");
  ASSERT_EQ(RunCli("simulate -p " + dir + "/four.json --dwell 20 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  const auto r = RunCli("calibrate " + dir + "/s -m norm-lm --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(FirstLine(r.err),
            "strapcal calibrate: norm-lm: 4 positions for the 6 parameters of model m6 (accel); need at least 6 positions");
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
}

TEST(CalibrateCli, RefusesTheTableThreeAccelerometerDesignNamingWhatCannotBeSeen) {
  const std::string dir = strapcal::test::TempDir("cal_t3");
  strapcal::WriteFileAtomic(dir + "/t3.json",
                            R"({"steps": [{"static": "ENU"}, {"static": "UNW"}, {"static": "NWU"}, {"static": "NUE"},
                                {"static": "SDE"}, {"static": "DES"}]})");
  ASSERT_EQ(RunCli("simulate -p " + dir + "/t3.json --dwell 20 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  const auto r = RunCli("calibrate " + dir + "/s -m norm-iterative -s accel --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("singular accel design"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("accel scale factor z and bias z cannot be separated"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
  // --accept-weak-design solves anyway (--force only overwrites outputs); on this singular design LM
  // then stops at its iteration limit, and --keep-unconverged writes that estimate. Warnings say both.
  const auto w = RunCli("calibrate " + dir + "/s -m norm-lm -s accel --accept-weak-design -q --out " + dir + "/r.json");
  EXPECT_EQ(w.exit_code, 1) << w.err;
  EXPECT_NE(w.err.find("--keep-unconverged writes the unconverged estimate"), std::string::npos) << w.err;
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
  const auto f = RunCli("calibrate " + dir + "/s -m norm-lm -s accel --accept-weak-design --keep-unconverged -q --out " +
                        dir + "/r.json");
  EXPECT_EQ(f.exit_code, 0) << f.err;
  EXPECT_NE(f.err.find("warning: accel accepted weak design: norm-lm: singular accel design"), std::string::npos) << f.err;
  EXPECT_NE(f.err.find("warning: kept unconverged: norm-lm: no convergence"), std::string::npos) << f.err;
  EXPECT_EQ(strapcal::LoadCalibration(dir + "/r.json").accel->status, strapcal::CalibrationStatus::kNoConvergence);
}

TEST(CalibrateCli, RefusesAPriorWithAZeroScaleFactor) {
  const std::string d = Session("best6");
  const std::string dir = strapcal::test::TempDir("cal_zero");
  strapcal::WriteFileAtomic(dir + "/prior.json", R"({"accel": {"scale_factor": [0, -1920, -1985], "bias": [0, 0, 0]}})");
  const auto r = RunCli("calibrate " + d + " -m norm-lm --prior " + dir + "/prior.json --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: " + dir +
                                  "/prior.json: accel.scale_factor[0] = 0 (counts per m/s^2); a scale factor must be "
                                  "non-zero");
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
}

TEST(CalibrateCli, RefusesNanInTheRecordingWithFileLineAndColumn) {
  const std::string d = Session("best6");
  const std::string dir = strapcal::test::TempDir("cal_nan");
  fs::copy(d, dir + "/s");
  std::string csv = strapcal::ReadFile(dir + "/s/imu.csv");
  std::size_t pos = 0;
  for (int line = 1; line < 500; ++line) pos = csv.find('\n', pos) + 1;  // start of line 500
  const std::size_t last_comma = csv.rfind(',', csv.find('\n', pos));
  csv.replace(last_comma + 1, csv.find('\n', pos) - last_comma - 1, "nan");
  strapcal::WriteFileAtomic(dir + "/s/imu.csv", csv);
  const auto r = RunCli("calibrate " + dir + "/s -m norm-lm --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("imu.csv:500:"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("expected a finite number, found \"nan\""), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
}

TEST(CalibrateCli, ReportsNonConvergenceAndWritesNoResult) {
  const std::string d = Session("best6");
  const std::string out = strapcal::test::TempDir("cal_nc") + "/r.json";
  const auto r = RunCli("calibrate " + d + " -m norm-iterative --max-iterations 1 --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("norm-iterative: no convergence"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CalibrateCli, SaysWhenAGyroCannotSenseEarthRate) {
  const std::string d = Session("best6", "mems");
  const std::string out = strapcal::test::TempDir("cal_mems") + "/r.json";
  const auto r = RunCli("calibrate " + d + " -m norm-lm -s gyro --out " + out);
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("the gyro cannot sense Earth rate"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CalibrateCli, RejectsAnUnknownMethodAndAMethodForTheWrongSensorAsBadUsage) {
  const std::string d = Session("best6");
  const std::string out = strapcal::test::TempDir("cal_usage") + "/r.json";
  auto r = RunCli("calibrate " + d + " -m nonsense --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: unknown method \"nonsense\"; expected one of norm-iterative, norm-lm, "
                              "tilt-aided, rate, known-attitude, six-position, pos24, systematic");
  r = RunCli("calibrate " + d + " -m rate -s accel --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: method rate calibrates gyros only; use --sensor gyro, or "
                              "pos24/known-attitude for accelerometers");
  r = RunCli("calibrate " + d + " -m norm-iterative --model m9 --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(fs::exists(out));
}

TEST(CalibrateCli, RateTestRefusesARunWithNoWholeTurn) {
  const std::string dir = strapcal::test::TempDir("cal_rate");
  ASSERT_EQ(RunCli("simulate -p rate --turns 1 --dwell 5 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  auto j = nlohmann::json::parse(strapcal::ReadFile(dir + "/s/session.json"));
  for (auto& r : j["rotations"]) r["end_s"] = r["start_s"].get<double>() + 20.0;  // 20 s at 10 deg/s: 0.56 turn
  strapcal::WriteFileAtomic(dir + "/s/session.json", j.dump());
  const auto r = RunCli("calibrate " + dir + "/s -m rate --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: rate test: run \"ENU+w\": the constant-rate window of 20.000 s at "
                              "10 deg/s holds 0.556 turn; need at least one whole turn (36.000 s)");
  EXPECT_FALSE(fs::exists(dir + "/r.json"));
}

TEST(CalibrateCli, KeepsAnExistingResultUnlessForced) {
  const std::string d = Session("best6");
  const std::string out = strapcal::test::TempDir("cal_exists") + "/r.json";
  strapcal::WriteFileAtomic(out, "precious");
  const auto r = RunCli("calibrate " + d + " -m norm-lm --out " + out);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(FirstLine(r.err), "strapcal calibrate: " + out + ": exists already; use --force to overwrite it");
  EXPECT_EQ(strapcal::ReadFile(out), "precious");
  EXPECT_EQ(RunCli("calibrate " + d + " -m norm-lm -q --force --out " + out).exit_code, 0);
  EXPECT_NE(strapcal::ReadFile(out), "precious");
}

TEST(CompareCli, RefusesResultsOfDifferentImus) {
  const std::string a = Session("best6"), b = Session("best6", "mems");
  const std::string dir = strapcal::test::TempDir("cmp_mismatch");
  ASSERT_EQ(RunCli("calibrate " + a + " -m norm-lm -s accel -q --out " + dir + "/a.json").exit_code, 0);
  ASSERT_EQ(RunCli("calibrate " + b + " -m norm-lm -s accel -q --out " + dir + "/b.json").exit_code, 0);
  const auto r = RunCli("compare " + dir + "/a.json " + dir + "/b.json --json " + dir + "/c.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("the results are not of the same IMU"), std::string::npos) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/c.json"));
}

TEST(CompareCli, WritesJsonAndCsvAndShowsErrorsAgainstTruth) {
  const std::string a = Session("best6");
  const std::string dir = strapcal::test::TempDir("cmp_ok");
  ASSERT_EQ(RunCli("calibrate " + a + " -m norm-lm -q --out " + dir + "/lm.json").exit_code, 0);
  ASSERT_EQ(RunCli("calibrate " + a + " -m tilt-aided -q --out " + dir + "/tilt.json").exit_code, 0);
  const auto r = RunCli("compare " + dir + "/lm.json " + dir + "/tilt.json --truth " + a + "/truth.json --json " + dir +
                        "/c.json --csv " + dir + "/c.csv");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("tilt-aided - norm-lm"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("err/sd"), std::string::npos);
  const auto j = nlohmann::json::parse(strapcal::ReadFile(dir + "/c.json"));
  EXPECT_EQ(j["channels"].size(), 6u);
  EXPECT_NE(strapcal::ReadFile(dir + "/c.csv").find("gyro,x,tilt-aided,"), std::string::npos);
}

TEST(DemoCli, ReplaysThePaperAndShowsTraditionalAndFieldResultsAgreeing) {
  const std::string dir = strapcal::test::TempDir("demo") + "/demo";
  const auto r = RunCli("demo --out " + dir);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("verdict: 24 of 24 field-vs-traditional differences within 3 combined sigma"), std::string::npos)
      << r.out;
  for (const char* f : {"/rate/imu.csv", "/paper24/session.json", "/field/truth.json", "/traditional.json",
                        "/field-norm-iterative.json", "/field-tilt-aided.json", "/comparison.json", "/comparison.csv"})
    EXPECT_TRUE(fs::exists(dir + f)) << f;
  // Every method's error against truth is reported.
  const auto j = nlohmann::json::parse(strapcal::ReadFile(dir + "/comparison.json"));
  for (const auto& ch : j["channels"])
    for (const auto& e : ch["estimates"]) EXPECT_FALSE(e["scale_factor_error_sigma"].is_null());
}
