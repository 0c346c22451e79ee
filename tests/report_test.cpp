// Tests of the HTML report (include/strapcal/report.hpp, strapcal report, calibrate --report-failure).
// The browser-side check (charts drawn, no network, no console errors) is tests/browser/.
#include "strapcal/report.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <regex>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_presets.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

using test::RunCli;
using test::TempDir;

// A small simulated FOG session (set by hand: 1 deg placement error), calibrated by the norm method, and its Allan deviation.
struct Fixture {
  std::string dir, session, result, allan;
};
// Removes the fixture's directory when the test process exits.
struct RemoveAtExit {
  std::string dir;
  ~RemoveAtExit() {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
};
const Fixture& Calibrated() {
  static const Fixture f = [] {
    Fixture x;
    x.dir = TempDir("report_" + std::to_string(::getpid()));  // ctest runs each TEST in its own process
    x.session = x.dir + "/s";
    x.result = x.dir + "/norm.json";
    x.allan = x.dir + "/allan.json";
    auto r = RunCli("simulate --imu paper-fog --procedure best6 --placement-error-deg 1 --dwell 20 --rate 50 --seed 7 --quiet --out " + x.session);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    r = RunCli("calibrate " + x.session + " --method norm-iterative --quiet --out " + x.result);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    r = RunCli("allan " + x.session + "/imu.csv --channels gx,ax --gyro-unit counts --accel-unit counts --quiet --out " + x.allan);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return x;
  }();
  static const RemoveAtExit cleanup{f.dir};
  return f;
}

int Count(const std::string& s, const std::string& what) {
  int n = 0;
  for (std::size_t p = 0; (p = s.find(what, p)) != std::string::npos; p += what.size()) ++n;
  return n;
}

TEST(Report, HoldsTheSummaryTheComparisonAndTheDataOfEveryChart) {
  const Fixture& f = Calibrated();
  ReportInput in;
  in.results = {LoadCalibration(f.result)};
  in.truth = LoadImuModel(f.session + "/truth.json");
  in.sessions = {f.session};
  in.allan_json = ReadFile(f.allan);
  in.allan_source = "allan.json";
  ReportStats st;
  const std::string h = ReportHtml(in, {}, &st);
  EXPECT_EQ(st.bytes, h.size());
  // 2 recordings + 2 triads x (3 convergence + 2 residual) + 4 estimate + 2 Allan charts.
  EXPECT_EQ(st.charts, 2 + 10 + 4 + 2);
  EXPECT_EQ(Count(h, "<div id=\"chart-"), st.charts);
  for (const char* s : {"<h2>Summary</h2>", "id=\"verdict\"", "latitude", "m/s^2", "deg/h", "norm-iterative",
                        "<pre id=\"comparison\">", "scale-factor coefficient lambda", "bias step mu",
                        "rms norm error", "norm residual per position", "outputs over time",
                        "estimate - truth with 1 sigma", "Allan deviation of gx", "upper bound", "fitted model",
                        "\"lambda (1)\"", "\"time (s)\"", "\"averaging time tau (s)\"", "var uPlot="})
    EXPECT_NE(h.find(s), std::string::npos) << s;
  EXPECT_NE(h.find("converged"), std::string::npos);
}

TEST(Report, RefersToNothingOutsideTheFile) {
  const Fixture& f = Calibrated();
  ReportInput in;
  in.results = {LoadCalibration(f.result)};
  in.sessions = {f.session};
  in.allan_json = ReadFile(f.allan);
  const std::string h = ReportHtml(in);
  const std::regex external(R"((src|href|action)\s*=\s*["']?\s*(https?:)?//)", std::regex::icase);
  EXPECT_FALSE(std::regex_search(h, external));
  EXPECT_EQ(h.find("<link"), std::string::npos);
  EXPECT_EQ(h.find("<script src"), std::string::npos);
  EXPECT_EQ(h.find("@import"), std::string::npos);
  EXPECT_NE(h.find("default-src 'none'"), std::string::npos);  // the page may not fetch anything
}

TEST(Report, DecimatesALongRecordingToAMinMaxEnvelope) {
  const Fixture& f = Calibrated();
  ReportInput in;
  in.results = {LoadCalibration(f.result)};
  in.sessions = {f.session};
  ReportOptions o;
  o.max_recording_points = 500;
  ReportStats st;
  const std::string h = ReportHtml(in, o, &st);
  EXPECT_GT(st.recording_samples, 6000u);
  EXPECT_EQ(st.recording_points, 500u);  // per channel
  EXPECT_NE(h.find("shown as a min/max envelope of 500 points"), std::string::npos);
  o.max_recording_points = 1;
  EXPECT_EQ(o.Validate(), "invalid option: max_recording_points = 1 (points); expected >= 2");
}

TEST(Report, EscapesTextSoLabelsCannotEndTheScript) {
  const Fixture& f = Calibrated();
  ReportInput in;
  in.results = {LoadCalibration(f.result)};
  in.labels = {"</script><script>alert(1)</script>"};
  const std::string h = ReportHtml(in);
  EXPECT_EQ(h.find("<script>alert(1)"), std::string::npos);
  EXPECT_NE(h.find("&lt;/script&gt;"), std::string::npos);
}

TEST(Report, SaysFailedForAResultThatDidNotConverge) {
  const Fixture& f = Calibrated();
  CalibrationResult r = LoadCalibration(f.result);
  ASSERT_TRUE(r.gyro);
  r.gyro->status = CalibrationStatus::kNoConvergence;  // as calibrate --keep-unconverged leaves it
  r.gyro->termination = "NO_CONVERGENCE (50 iterations, max|lambda-1| 1e-06, max|mu/K|/R 1e-07, tolerance 1e-10)";
  ReportInput in;
  in.results = {r};
  const std::string h = ReportHtml(in);
  EXPECT_NE(h.find("Verdict: FAILED.</b><br>norm-iterative gyro did not converge: NO_CONVERGENCE (50 iterations"),
            std::string::npos);
  EXPECT_NE(h.find("gyro m6: NOT CONVERGED"), std::string::npos);
  EXPECT_NE(h.find("gyro scale-factor coefficient lambda"), std::string::npos);  // the trace shows why
}

TEST(CalibrationFailure, RoundTripsThroughJsonAndIsRecognized) {
  CalibrationFailure f;
  f.message = "norm-lm: singular accel design";
  f.method = "norm-lm";
  f.sensor = "both";
  f.source = "field";
  f.positions = {"ENU", "ESD"};
  f.site = Site::At(43.88, 220.0);
  const std::string j = ToJson(f);
  EXPECT_TRUE(IsCalibrationFailureJson(j));
  EXPECT_FALSE(IsCalibrationFailureJson("{\"format\": \"strapcal-calibration\"}"));
  EXPECT_FALSE(IsCalibrationFailureJson("not json"));
  const CalibrationFailure g = CalibrationFailureFromJson(j, "f.json");
  EXPECT_EQ(g.message, f.message);
  EXPECT_EQ(g.positions, f.positions);
  ASSERT_TRUE(g.site);
  EXPECT_NEAR(g.site->gravity_mps2, f.site->gravity_mps2, 1e-12);
  try {
    CalibrationFailureFromJson(R"({"format": "strapcal-calibration-failure", "message": 3})", "f.json");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "f.json: message: expected a string");
  }
}

TEST(CalibrateCli, WritesAFailureRecordThatTheReportExplains) {
  const Fixture& f = Calibrated();
  const std::string rec = f.dir + "/failure.json", html = f.dir + "/failure.html";
  std::filesystem::remove(rec);
  std::filesystem::remove(html);
  // A MEMS gyro does not see the Earth rate: the norm method refuses it.
  const std::string mems = f.dir + "/mems";
  auto r = RunCli("simulate --imu mems --procedure best6 --dwell 10 --rate 50 --quiet --out " + mems);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = RunCli("calibrate " + mems + " --method norm-iterative --quiet --out " + f.dir + "/never.json --report-failure " +
             rec);
  EXPECT_EQ(r.exit_code, 1) << r.err;
  EXPECT_NE(r.err.find("the gyro cannot sense Earth rate"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(f.dir + "/never.json"));
  ASSERT_TRUE(std::filesystem::exists(rec)) << r.err;
  const CalibrationFailure fail = CalibrationFailureFromJson(ReadFile(rec), rec);
  EXPECT_EQ(fail.method, "norm-iterative");
  EXPECT_EQ(fail.positions.size(), 6u);

  r = RunCli("report " + rec + " --session " + mems + " --quiet --out " + html);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string h = ReadFile(html);
  EXPECT_NE(h.find("Verdict: FAILED."), std::string::npos);
  EXPECT_NE(h.find("Calibration failed: norm-iterative (both)"), std::string::npos);
  EXPECT_NE(h.find("a MEMS gyro does not see the 15 deg/h Earth rate"), std::string::npos);
  EXPECT_NE(h.find("The session has 6 static positions: ENU, ESD, NUE, SDE, UEN, DES."), std::string::npos);
  EXPECT_EQ(h.find("norm residual per position"), std::string::npos);  // no empty estimate plots
  EXPECT_NE(h.find("outputs over time"), std::string::npos);           // the recording still shows

  // Without a session, the page says there is nothing to plot, and why.
  r = RunCli("report " + rec + " --quiet --force --out " + html);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(ReadFile(html).find("No charts: no calibration produced an estimate (see Failures above)."),
            std::string::npos);
}

TEST(ReportCli, KeepsAnExistingReportUnlessForced) {
  const Fixture& f = Calibrated();
  const std::string html = f.dir + "/keep.html";
  WriteFileAtomic(html, "mine");
  auto r = RunCli("report " + f.result + " --out " + html);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "strapcal report: " + html + ": exists already; use --force to overwrite it\n");
  EXPECT_EQ(ReadFile(html), "mine");
  r = RunCli("report " + f.result + " --allan " + f.allan + " --force --out " + html);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("charts"), std::string::npos);
  EXPECT_NE(ReadFile(html).find("Allan deviation of ax"), std::string::npos);
}

}  // namespace
}  // namespace strapcal
