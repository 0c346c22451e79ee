// `strapcal calibrate --method systematic` end to end: simulated sessions with
// known truth through the CLI, the result file read back, every filter term
// against truth within the bound for the number of checks; then report and
// compare on that result.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <fmt/format.h>
#include <map>
#include <sstream>
#include <nlohmann/json.hpp>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/session.hpp"
#include "strapcal/settings.hpp"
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

TEST(SystematicCli, EstimatesTheLeverArmsOfASimulatedSizeEffectAndWritesTheTraceAsCsv) {
  const std::string dir = test::FreshSession(
      "sys_lever", "--imu nav-fog --procedure sys19 --seed 5 --output increments --lever-arms-mm typical -q");
  ASSERT_TRUE(std::filesystem::exists(dir + "/truth.json")) << dir;
  const std::string out = dir + "/lever.json", trace = dir + "/trace.csv";
  const auto r = test::RunCli(fmt::format(
      "calibrate {} -m systematic --samples increments --lever-arms --trace {} -q --force --out {}", dir, trace, out));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  // Every lever-arm term against truth.json's accel_lever_arms_m (relative to accelerometer z's place).
  const CalibrationResult res = LoadCalibration(out);
  ASSERT_TRUE(res.state_trace);
  const StateTrace& st = *res.state_trace;
  const auto truth = nlohmann::json::parse(std::ifstream(dir + "/truth.json"))["accel_lever_arms_m"];
  const std::string xyz = "xyz";
  int levers = 0;
  const double bound = test::SigmaBound(6);
  for (std::size_t i = 0; i < st.terms.size(); ++i) {
    const std::string& n = st.terms[i];
    if (n.rfind("accel_lever_arm_", 0) != 0) continue;
    ++levers;
    const int comp = static_cast<int>(xyz.find(n.back()));
    const double t = truth[std::string(1, n[16])][comp].get<double>() - truth["z"][comp].get<double>();
    const Eigen::Index k = static_cast<Eigen::Index>(i);
    EXPECT_EQ(st.units[i], "m");
    EXPECT_LT(std::abs(st.value(k) - t), bound * st.sd(k)) << n << " " << st.value(k) << " m, truth " << t << " m";
  }
  EXPECT_EQ(levers, 6);
  // The trace: a header naming each term's unit, one line per point, each 1-sigma in that unit.
  std::ifstream in(trace);
  std::string header, line;
  ASSERT_TRUE(std::getline(in, header));
  EXPECT_EQ(header.rfind("t (s),gyro_bias_x sd (deg/h),", 0), 0u) << header;
  EXPECT_NE(header.find(",accel_lever_arm_x_x sd (mm)"), std::string::npos) << header;
  EXPECT_NE(header.find(",gyro_scale_factor_x sd (ppm)"), std::string::npos) << header;
  std::size_t rows = 0;
  std::vector<double> last;
  while (std::getline(in, line)) {
    ++rows;
    last.clear();
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) last.push_back(std::stod(cell));
  }
  EXPECT_EQ(rows, st.t_s.size());
  ASSERT_EQ(last.size(), st.terms.size() + 1);
  EXPECT_NEAR(last[0], st.t_s.back(), 1e-5);
  // The last point's 1-sigma is the reported one (in mm for a lever arm, deg/h for a gyro bias).
  for (std::size_t i = 0; i < st.terms.size(); ++i) {
    const auto [f, unit] = StateTermEngineeringUnit(st.units[i]);
    EXPECT_NEAR(last[i + 1], st.sd(static_cast<Eigen::Index>(i)) * f, 1e-5 * st.sd(static_cast<Eigen::Index>(i)) * f)
        << st.terms[i] << " (" << unit << ")";
  }
}

TEST(SystematicCli, ApplyTurnsIncrementsIntoCalibratedIncrementsAndRefusesToReadThemAsRates) {
  const std::string dir = Simulated("sys19", 1);
  const std::string cal = dir + "/apply_cal.json", out = dir + "/applied.csv";
  ASSERT_EQ(test::RunCli(fmt::format("calibrate {} -m systematic --samples increments -q --force --out {}", dir, cal)).exit_code, 0);
  // Read as rates: refused, saying how to read it.
  const auto bad = test::RunCli(fmt::format("apply -c {} {}/imu.csv --force -o {}", cal, dir, out));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.err.find("give --samples increments"), std::string::npos) << bad.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  const auto ok = test::RunCli(fmt::format("apply -c {} {}/imu.csv --samples increments --force -o {}", cal, dir, out));
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  // At each rest the mean calibrated dv/dt is gravity and dtheta/dt the Earth rate, within the bound from
  // the result's 1-sigma of the accelerometer (gyro) terms and the white noise of the rest's mean.
  const CalibrationResult res = LoadCalibration(cal);
  const Session session = LoadSession(dir);
  const Site site = session.site.value();
  const nlohmann::json truth = nlohmann::json::parse(std::ifstream(dir + "/truth.json"));
  double var_f = 0, var_w = 0, white_f = 0, white_w = 0;
  for (int i = 0; i < 3; ++i) {
    const double g = site.gravity_mps2, om = site.earth_rate_radps;
    var_f += std::pow(res.accel->bias_sd(i) / res.accel->scale_factor(i), 2) +
             std::pow(g * res.accel->scale_factor_sd(i) / res.accel->scale_factor(i), 2) +
             std::pow(g * res.accel->misalignment_sd.value_or(Eigen::Matrix3d::Zero()).row(i).sum(), 2);
    var_w += std::pow(res.gyro->bias_sd(i) / res.gyro->scale_factor(i), 2) +
             std::pow(om * res.gyro->scale_factor_sd(i) / res.gyro->scale_factor(i), 2) +
             std::pow(om * res.gyro->misalignment_sd.value_or(Eigen::Matrix3d::Zero()).row(i).sum(), 2);
    white_f += std::pow(truth["accel"]["white_noise_density"][i].get<double>(), 2);
    white_w += std::pow(truth["gyro"]["white_noise_density"][i].get<double>(), 2);
    // The drift of one rest's bias about the session's mean (bias instability, an upper bound).
    var_f += std::pow(truth["accel"]["bias_instability"][i].get<double>(), 2);
    var_w += std::pow(truth["gyro"]["bias_instability"][i].get<double>(), 2);
  }
  std::ifstream in(out);
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,dtheta_x,dtheta_y,dtheta_z,dv_x,dv_y,dv_z");
  std::vector<std::array<double, 7>> rows;
  while (std::getline(in, line)) {
    std::array<double, 7> v{};
    std::stringstream ss(line);
    std::string cell;
    for (double& x : v) {
      std::getline(ss, cell, ',');
      x = std::stod(cell);
    }
    rows.push_back(v);
  }
  const double bound = test::SigmaBound(2 * static_cast<int>(session.positions.size()));
  for (const SessionPosition& p : session.positions) {
    Eigen::Vector3d th = Eigen::Vector3d::Zero(), dv = Eigen::Vector3d::Zero();
    double t0 = -1, t1 = 0;
    for (std::size_t k = 1; k < rows.size(); ++k)
      if (rows[k - 1][0] >= p.start_s + 1 && rows[k][0] <= p.end_s - 1) {
        if (t0 < 0) t0 = rows[k - 1][0];
        t1 = rows[k][0];
        th += Eigen::Vector3d(rows[k][1], rows[k][2], rows[k][3]);
        dv += Eigen::Vector3d(rows[k][4], rows[k][5], rows[k][6]);
      }
    const double T = t1 - t0;
    ASSERT_GT(T, 5.0) << p.label;
    const double sd_f = std::sqrt(var_f + white_f / T), sd_w = std::sqrt(var_w + white_w / T);
    EXPECT_LT(std::abs(dv.norm() / T - site.gravity_mps2), bound * sd_f) << p.label;
    EXPECT_LT(std::abs(th.norm() / T - site.earth_rate_radps), bound * sd_w) << p.label;
  }
}

TEST(SystematicCli, BatchSettingsSetWhatTheRecordingsHoldTheFrameAndTheOptionalStates) {
  CalibrateOptions o;
  ApplyCalibrateSettings(R"({"method": "systematic", "samples": "increments", "frame": "gyros", "second_order": true,
                             "lever_arms": true})",
                         "manifest.json: calibrate", &o, "");
  EXPECT_EQ(o.method, Method::kSystematic);
  EXPECT_EQ(o.systematic.samples, SampleOutput::kIncrements);
  EXPECT_EQ(o.systematic.frame, SystematicFrame::kGyros);
  EXPECT_TRUE(o.systematic.second_order);
  EXPECT_TRUE(o.systematic.lever_arms);
  try {
    ApplyCalibrateSettings(R"({"samples": "pulses"})", "manifest.json: calibrate", &o, "");
    ADD_FAILURE() << "no UsageError";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("rates or increments"), std::string::npos) << e.what();
  }
}
