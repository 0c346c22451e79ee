// A production batch (batch.hpp): simulated units checked against their truth,
// a failing unit that does not stop the batch, limits, restart, the manifest's
// messages and the CLI command.
#include "strapcal/batch.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "strapcal/error.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

// A manifest of `n` simulated best6 paper-fog units (short dwells) plus `extra` units.
json SimulatedManifest(int n, json extra = json::array(), json limits = json::object()) {
  return {{"format", "strapcal-batch"},
          {"version", 1},
          {"defaults", {{"simulate", {{"procedure", "best6"}, {"imu", "paper-fog"}, {"dwell_s", 60}}}}},
          {"limits", limits},
          {"simulate_units", {{"count", n}, {"first_seed", 11}, {"serial_prefix", "SIM-"}}},
          {"units", extra}};
}

Manifest Parse(const json& j, const std::string& dir = "/tmp") {
  return ManifestFromJsonText(j.dump(), "manifest.json", dir);
}

double WorstAbs(const BatchUnitResult& u, const std::string& group) {
  double w = 0;
  for (const char* a : {"_x", "_y", "_z"}) w = std::max(w, std::abs(u.Metric(group + a)));
  return w;
}

TEST(Batch, SimulatedUnitsRecoverTheirTruthWithinTheReportedSigma) {
  const Manifest m = Parse(SimulatedManifest(4));
  BatchOptions o;
  o.jobs = 2;
  const BatchSummary s = RunBatch(m, o);
  ASSERT_EQ(s.units.size(), 4u);
  EXPECT_EQ(s.passed, 4u);
  EXPECT_EQ(s.calibrated, 4u);
  for (const auto& u : s.units) {
    SCOPED_TRACE(u.serial);
    EXPECT_EQ(u.verdict, UnitVerdict::kPass) << u.message;
    // Errors against truth, each in its own reported 1-sigma: within 5 sigma
    // (probability of a false alarm over 4 units x 12 figures below 3e-5).
    for (const char* g : {"gyro_sf_error_sigma", "gyro_bias_error_sigma", "accel_sf_error_sigma", "accel_bias_error_sigma"}) {
      ASSERT_TRUE(std::isfinite(u.Metric(std::string(g) + "_x"))) << g;
      EXPECT_LT(WorstAbs(u, g), 5.0) << g;
    }
    EXPECT_TRUE(std::isfinite(u.Metric("gyro_bias_degph_z")));
  }
  // The summary's Monte Carlo view agrees: the rms error in sigma is of order 1.
  const json j = json::parse(s.ToJson());
  EXPECT_EQ(j["passed"], 4);
  EXPECT_LT(j["truth_errors"]["gyro_sf_error_sigma_x"]["rms"].get<double>(), 4.0);
}

TEST(Batch, AUnitThatCannotBeReadIsReportedAndTheOthersAreCalibrated) {
  const json bad = json::array({{{"serial", "BAD-1"}, {"input", "no/such/session.json"}}});
  const Manifest m = Parse(SimulatedManifest(2, bad));
  BatchOptions o;
  o.jobs = 2;
  const BatchSummary s = RunBatch(m, o);
  ASSERT_EQ(s.units.size(), 3u);
  EXPECT_EQ(s.passed, 2u);
  EXPECT_EQ(s.errors, 1u);
  const auto& u = s.units[0];  // manifest order: "units" first
  EXPECT_EQ(u.serial, "BAD-1");
  EXPECT_EQ(u.verdict, UnitVerdict::kError);
  EXPECT_NE(u.message.find("no/such/session.json: cannot open the file"), std::string::npos) << u.message;
}

TEST(Batch, ALimitOutsideWhichAUnitFallsFailsItAndNamesTheCheck) {
  const Manifest m = Parse(SimulatedManifest(1, json::array(), {{"max_gyro_bias_degph", 1e-9}}));
  const BatchSummary s = RunBatch(m, BatchOptions{});
  ASSERT_EQ(s.units.size(), 1u);
  const auto& u = s.units[0];
  EXPECT_EQ(u.status, CalibrationStatus::kConverged);
  EXPECT_EQ(u.verdict, UnitVerdict::kFail);
  ASSERT_FALSE(u.failed_checks.empty());
  EXPECT_NE(u.failed_checks[0].find("gyro_bias_degph_"), std::string::npos) << u.failed_checks[0];
  EXPECT_NE(u.message.find("outside limits"), std::string::npos);
  // A limit that cannot be checked (no previous calibration) is a note, not a failure.
  const Manifest m2 = Parse(SimulatedManifest(1, json::array(), {{"max_gyro_scale_factor_change_ppm", 10}}));
  const BatchSummary s2 = RunBatch(m2, BatchOptions{});
  EXPECT_EQ(s2.units[0].verdict, UnitVerdict::kPass);
  ASSERT_EQ(s2.units[0].notes.size(), 1u);
  EXPECT_NE(s2.units[0].notes[0].find("no previous gyro calibration"), std::string::npos);
}

TEST(Batch, ScaleFactorChangeIsMeasuredAgainstThePreviousCalibration) {
  const std::string dir = test::TempDir("batch_previous");
  BatchOptions o;
  o.out_dir = dir + "/first";
  const BatchSummary first = RunBatch(Parse(SimulatedManifest(1), dir), o);
  ASSERT_EQ(first.passed, 1u);
  const std::string prev = first.units[0].result_file;
  ASSERT_TRUE(fs::exists(prev));
  // The same unit (same seed) against its own result: no change at all.
  json m = SimulatedManifest(1, json::array(), {{"max_gyro_scale_factor_change_ppm", 1e-6}});
  m["defaults"]["previous"] = prev;
  const BatchSummary again = RunBatch(Parse(m, dir), BatchOptions{});
  ASSERT_EQ(again.units.size(), 1u);
  EXPECT_EQ(again.units[0].verdict, UnitVerdict::kPass) << again.units[0].message;
  EXPECT_EQ(WorstAbs(again.units[0], "gyro_sf_change_ppm"), 0.0);
  EXPECT_EQ(WorstAbs(again.units[0], "accel_bias_change_ug"), 0.0);
}

TEST(Batch, ARestartedBatchSkipsTheUnitsAlreadyDone) {
  const std::string dir = test::TempDir("batch_restart");
  const Manifest m = Parse(SimulatedManifest(3), dir);
  BatchOptions o;
  o.out_dir = dir + "/out";
  o.jobs = 2;
  const BatchSummary s1 = RunBatch(m, o);
  EXPECT_EQ(s1.calibrated, 3u);
  for (const auto& u : s1.units) EXPECT_TRUE(fs::exists(dir + "/out/units/" + u.serial + ".json")) << u.serial;
  EXPECT_TRUE(fs::exists(dir + "/out/summary.csv"));
  EXPECT_TRUE(fs::exists(dir + "/out/summary.json"));
  // As if interrupted after two units: one unit's row is missing.
  fs::remove(dir + "/out/units/SIM-2.unit.json");
  std::size_t calls = 0;
  o.progress = [&calls](const BatchProgress&) { ++calls; };
  const BatchSummary s2 = RunBatch(m, o);
  EXPECT_EQ(s2.skipped, 2u);
  EXPECT_EQ(s2.calibrated, 1u);
  EXPECT_EQ(s2.passed, 3u);
  EXPECT_FALSE(s2.units[1].skipped);
  EXPECT_EQ(calls, 2u);  // the start, and the one unit calibrated
  // Rows read back carry the same figures as the run that made them.
  EXPECT_EQ(s2.units[0].Metric("gyro_bias_degph_x"), s1.units[0].Metric("gyro_bias_degph_x"));
  // A unit whose settings changed is done again.
  json changed = SimulatedManifest(3);
  changed["defaults"]["simulate"]["dwell_s"] = 61;
  const BatchSummary s3 = RunBatch(Parse(changed, dir), o);
  EXPECT_EQ(s3.calibrated, 3u);
}

TEST(Batch, AManifestWithAnUnknownKeyIsRefusedNamingTheUnitAndKey) {
  json m = SimulatedManifest(1, json::array({{{"serial", "U1"}, {"input", "a.csv"}, {"trim", 2}}}));
  try {
    Parse(m);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("manifest.json: units[0]: unknown key \"trim\""), std::string::npos) << w;
  }
  json dup = SimulatedManifest(1, json::array({{{"serial", "SIM-1"}, {"input", "a.csv"}}}));
  EXPECT_THROW(Parse(dup), UsageError);
  json bad_serial = SimulatedManifest(1, json::array({{{"serial", "../x"}, {"input", "a.csv"}}}));
  EXPECT_THROW(Parse(bad_serial), UsageError);
  json bad_word = SimulatedManifest(1);
  bad_word["defaults"]["calibrate"] = {{"method", "norm"}};
  try {
    Parse(bad_word);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown method \"norm\""), std::string::npos) << e.what();
  }
}

TEST(BatchCli, WritesTheSummaryAndExitsNonZeroWhenAUnitDoesNotPass) {
  const std::string dir = test::TempDir("batch_cli");
  {
    std::ofstream f(dir + "/manifest.json");
    f << SimulatedManifest(2, json::array({{{"serial", "BAD-1"}, {"input", "missing.csv"}}})).dump();
  }
  const auto r = test::RunCli("batch " + dir + "/manifest.json --out " + dir + "/out --jobs 2");
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.out.find("batch: 3 units: 2 pass, 0 fail, 1 error"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("1 of 3 units did not pass"), std::string::npos) << r.err;
  std::ifstream csv(dir + "/out/summary.csv");
  std::string header, line;
  std::getline(csv, header);
  EXPECT_EQ(header.rfind("serial,verdict,status,", 0), 0u) << header;
  int rows = 0;
  while (std::getline(csv, line)) ++rows;
  EXPECT_EQ(rows, 3);
  // A bad manifest: usage error, nothing written.
  {
    std::ofstream f(dir + "/bad.json");
    f << R"({"format":"strapcal-batch","version":2,"units":[]})";
  }
  const auto b = test::RunCli("batch " + dir + "/bad.json --out " + dir + "/out2");
  EXPECT_EQ(b.exit_code, 2) << b.err;
  EXPECT_NE(b.err.find("\"version\" is 2; expected 1"), std::string::npos) << b.err;
  EXPECT_FALSE(fs::exists(dir + "/out2"));
}

}  // namespace
}  // namespace strapcal
