// `strapcal calibrate --method systematic` end to end: simulated sessions with
// known truth through the CLI, the result file read back, every filter term
// against truth within the bound for the number of checks; then report and
// compare on that result.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <fmt/format.h>
#include <map>
#include <nlohmann/json.hpp>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/session.hpp"
#include "strapcal/systematic.hpp"
#include "test_util.hpp"

using namespace strapcal;

namespace {

// The truth of each filter term of `r` (a systematic result), in the terms'
// units: session biases as B/K, scale factors relative to the prior's,
// misalignments and K2 in the result's frame (SystematicFrameEquivalent).
std::map<std::string, double> TruthOfTerms(const CalibrationResult& r, const std::string& truth_file,
                                           const ImuModel& prior, SystematicFrame frame) {
  const ImuModel t = SystematicFrameEquivalent(LoadTruthForComparison(truth_file), frame);
  std::map<std::string, double> out;
  const std::string xyz = "xyz";
  for (const std::string& n : r.state_trace->terms) {
    const bool gyro = n.rfind("gyro", 0) == 0;
    const TriadModel& m = gyro ? t.gyro : t.accel;
    const TriadModel& p = gyro ? prior.gyro : prior.accel;
    const int a = static_cast<int>(xyz.find(n.back()));
    if (n.find("bias") != std::string::npos) out[n] = m.bias(a) / m.scale_factor(a);
    else if (n.find("scale_factor") != std::string::npos) out[n] = m.scale_factor(a) / p.scale_factor(a) - 1.0;
    else if (n.find("misalignment") != std::string::npos) out[n] = m.misalignment(static_cast<int>(xyz.find(n[n.size() - 2])), a);
    else out[n] = m.second_order(a);
  }
  return out;
}

// Largest |estimate - truth| / sigma over the terms of a result file.
double LargestZ(const std::string& result_file, const std::string& dir, SystematicFrame frame, const std::string& what) {
  const CalibrationResult r = LoadCalibration(result_file);
  EXPECT_EQ(r.method, "systematic");
  EXPECT_EQ(r.status, CalibrationStatus::kConverged);
  if (!r.state_trace) {
    ADD_FAILURE() << what << ": no state_trace in " << result_file;
    return 1e9;
  }
  const ImuModel prior = LoadSession(dir).nominal.value();
  const auto truth = TruthOfTerms(r, dir + "/truth.json", prior, frame);
  const StateTrace& st = *r.state_trace;
  double worst = 0;
  for (std::size_t i = 0; i < st.terms.size(); ++i) {
    const Eigen::Index k = static_cast<Eigen::Index>(i);
    const double z = (st.value(k) - truth.at(st.terms[i])) / st.sd(k);
    if (std::abs(z) > 3.5) std::printf("  %s: %s z = %+.2f\n", what.c_str(), st.terms[i].c_str(), z);
    worst = std::max(worst, std::abs(z));
  }
  return worst;
}

std::string Simulated(const std::string& proc, int seed) {
  return test::FreshSession(fmt::format("sys_{}_{}", proc, seed),
                            fmt::format("--imu nav-fog --procedure {} --seed {} --output increments -q", proc, seed));
}

}  // namespace

TEST(SystematicCli, CalibratesSys19AndHandSequenceSessionsOfANavFogWithEveryTermWithinTheBoundOfTruth) {
  const int seeds = 3;
  const double bound = test::SigmaBound(2 * seeds * 21);
  double worst = 0;
  for (const char* proc : {"sys19", "hand-sequence"})
    for (int seed = 1; seed <= seeds; ++seed) {
      const std::string dir = Simulated(proc, seed);
      ASSERT_TRUE(std::filesystem::exists(dir + "/session.json")) << dir;
      const std::string out = dir + "/systematic.json";
      const auto r = test::RunCli(fmt::format("calibrate {} --method systematic --samples increments -q --force --out {}", dir, out));
      ASSERT_EQ(r.exit_code, 0) << r.err;
      const std::string what = fmt::format("{} seed {}", proc, seed);
      const double z = LargestZ(out, dir, SystematicFrame::kAccelerometers, what);
      EXPECT_LT(z, bound) << what;
      worst = std::max(worst, z);
      const auto j = nlohmann::json::parse(std::ifstream(out));
      EXPECT_EQ(j["state_trace"]["terms"].size(), 21u);
      EXPECT_EQ(j["gyro"]["chi2"]["rejected"], false) << what;  // the innovations fit the noise model
    }
  std::printf("[ figures ] CLI, %d results: largest |error|/sigma %.2f (bound %.2f)\n", 2 * seeds, worst, bound);
}

TEST(SystematicCli, CalibratesARecordingAloneOnItsDetectedRestsWithThePriorAndLatitudeGiven) {
  const std::string dir = Simulated("hand-sequence", 1);
  // The prior: the session's nominal values, as a user's factory file.
  const nlohmann::json s = nlohmann::json::parse(std::ifstream(dir + "/session.json"));
  std::ofstream(dir + "/prior.json") << s["nominal"].dump(1);
  const std::string out = dir + "/detected.json";
  const auto r = test::RunCli(fmt::format("calibrate {0}/imu.csv --method systematic --samples increments --latitude "
                                          "43.88 --height 220 --prior {0}/prior.json --force --out {1}",
                                          dir, out));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("filter terms (21"), std::string::npos) << r.out;
  EXPECT_LT(LargestZ(out, dir, SystematicFrame::kAccelerometers, "detected rests"), test::SigmaBound(21));
}

TEST(SystematicCli, TheGyroFrameGivesTheSameIMUWithinTheBoundOfTruth) {
  const std::string dir = Simulated("sys19", 1);
  const std::string out = dir + "/gyro_frame.json";
  const auto r = test::RunCli(fmt::format("calibrate {} -m systematic --samples increments --frame gyros -q --force --out {}", dir, out));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_LT(LargestZ(out, dir, SystematicFrame::kGyros, "gyro frame"), test::SigmaBound(21));
}

TEST(SystematicCli, ReportShowsTheStateSigmaChartsAndTermsAndCompareAcceptsTheResult) {
  const std::string dir = Simulated("sys19", 2);
  const std::string a = dir + "/a.json", b = dir + "/b.json";
  ASSERT_EQ(test::RunCli(fmt::format("calibrate {} -m systematic --samples increments -q --force --out {}", dir, a)).exit_code, 0);
  ASSERT_EQ(test::RunCli(fmt::format("calibrate {} -m systematic --samples increments --frame gyros -q --force --out {}", dir, b)).exit_code, 0);
  const auto rep = test::RunCli(fmt::format("report {0} {1} --label accel-frame --label gyro-frame --truth {2}/truth.json "
                                            "--force --out {2}/page.html", a, b, dir));
  ASSERT_EQ(rep.exit_code, 0) << rep.err;
  std::ifstream in(dir + "/page.html");
  const std::string html((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_NE(html.find("State 1-sigma against time"), std::string::npos);
  EXPECT_NE(html.find("accel-frame: gyro scale factor 1-sigma"), std::string::npos);
  EXPECT_NE(html.find("rms zero-velocity innovation per rest"), std::string::npos);
  EXPECT_NE(html.find("id=\"terms-gyro-frame\""), std::string::npos);
  EXPECT_NE(html.find("gyro_misalignment_xy"), std::string::npos);
  EXPECT_EQ(html.find("norm residual per position"), std::string::npos);  // not a norm method's chart
  // Compare: against truth (scale factor and session bias) and the two frames against each other.
  const auto cmp = test::RunCli(fmt::format("compare {} {} --truth {}/truth.json --json {}/cmp.json --force", a, b, dir, dir));
  ASSERT_EQ(cmp.exit_code, 0) << cmp.err;
  const auto j = nlohmann::json::parse(std::ifstream(dir + "/cmp.json"));
  ASSERT_TRUE(j.contains("channels")) << j.dump();
  const double bound = test::SigmaBound(2 * 6 * 2);
  for (const auto& ch : j["channels"])
    for (const auto& e : ch["estimates"]) {
      EXPECT_LT(std::abs(e["scale_factor_error_sigma"].get<double>()), bound) << ch.dump();
      EXPECT_LT(std::abs(e["bias_error_sigma"].get<double>()), bound) << ch.dump();
    }
}
