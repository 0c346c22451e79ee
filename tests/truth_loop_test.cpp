// The truth loop through the CLI: for every calibration method, several
// seeds, `strapcal simulate` then `strapcal calibrate` (the built binary),
// and result.json against truth.json within nσ of the reported 1σ, with nσ
// set for the number of checks of the test (test_util.hpp SigmaBound).
// `compare --truth`'s error columns equal the ones computed here.
// Each seed runs in a fresh temporary folder (TempDir removes any old one).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "test_util.hpp"

namespace {

using nlohmann::json;
using strapcal::test::RunCli;

// The IMU of a case: the preset as it is (white noise, bias instability and
// random walk: biases compared with truth.json's session_bias, the turn-on
// bias plus the mean drift over the dwells), without misalignment for the
// models that have none (m6), or with white noise only where the reported σ
// do not yet cover flicker (docs/testing.md, known gaps).
enum class Imu { kPreset, kPresetNoMisalignment, kWhite, kWhiteNoMisalignment };

struct Case {
  std::string name;       // also the temporary folder's
  std::string simulate;   // arguments of `strapcal simulate` (without -i, --seed and --out)
  std::string preset;     // IMU preset the parameters come from
  Imu imu;
  std::string calibrate;  // arguments of `strapcal calibrate` after the session (without --out)
  std::vector<std::string> triads = {"gyro", "accel"};
  bool misalignment = false;  // compare E too (same convention as truth.json)
};

// Seeds per case: STRAPCAL_TRUTH_SEEDS (make test-long), else 5.
int Seeds() {
  if (const char* e = std::getenv("STRAPCAL_TRUTH_SEEDS"); e && std::atoi(e) >= 3) return std::atoi(e);
  return 5;
}

double Num(const json& j) { return j.get<double>(); }

struct Outcome {
  json result, truth;
  std::string dir;
};

// The case's IMU parameter file, from the preset's truth.json (written by `simulate`).
std::string ImuFile(const Case& c) {
  const std::string dir = strapcal::test::TempDir("truth_imu_" + c.name);
  const auto s = RunCli(fmt::format("simulate {} -i {} -q --seed 1 --out {}/preset", c.simulate, c.preset, dir));
  EXPECT_EQ(s.exit_code, 0) << s.err;
  json t = json::parse(strapcal::ReadFile(dir + "/preset/truth.json"));
  for (const char* triad : {"gyro", "accel"}) {
    if (c.imu == Imu::kWhite || c.imu == Imu::kWhiteNoMisalignment) {
      t[triad]["bias_instability"] = {0.0, 0.0, 0.0};
      t[triad]["random_walk"] = {0.0, 0.0, 0.0};
    }
    if (c.imu == Imu::kWhiteNoMisalignment || c.imu == Imu::kPresetNoMisalignment)
      t[triad]["misalignment"] = json::array({{0, 0, 0}, {0, 0, 0}, {0, 0, 0}});
    t[triad].erase("session_bias");  // the preset run's; this IMU's come from each simulation
  }
  const std::string f = dir + "/imu.json";
  std::ofstream(f) << t.dump(1);
  return f;
}

Outcome SimulateAndCalibrate(const Case& c, int seed, const std::string& imu) {
  Outcome r;
  r.dir = strapcal::test::TempDir(fmt::format("truth_{}_{}", c.name, seed));
  const auto s = RunCli(fmt::format("simulate {} -i {} -q --seed {} --out {}", c.simulate, imu, seed, r.dir));
  EXPECT_EQ(s.exit_code, 0) << s.err;
  const auto k = RunCli(fmt::format("calibrate {} {} -q --out {}/result.json", r.dir, c.calibrate, r.dir));
  EXPECT_EQ(k.exit_code, 0) << c.name << " seed " << seed << ": " << k.err;
  if (s.exit_code != 0 || k.exit_code != 0) return r;
  r.result = json::parse(strapcal::ReadFile(r.dir + "/result.json"));
  r.truth = json::parse(strapcal::ReadFile(r.dir + "/truth.json"));
  return r;
}

// Every estimate of every seed within nσ of truth; nσ for all the checks of the case.
void ExpectTruthWithinSigma(const Case& c) {
  const int seeds = Seeds();
  const int per_triad = 6 + (c.misalignment ? 6 : 0);
  const double nsig = strapcal::test::SigmaBound(seeds * static_cast<int>(c.triads.size()) * per_triad);
  double worst = 0;
  std::string worst_what;
  const std::string imu = ImuFile(c);
  for (int seed = 1; seed <= seeds; ++seed) {
    const Outcome r = SimulateAndCalibrate(c, 100 + seed, imu);
    if (r.result.is_null()) continue;
    for (const std::string& t : c.triads) {
      ASSERT_TRUE(r.result.contains(t)) << c.name << ": no " << t << " in result.json";
      const json& e = r.result[t];
      const json& tr = r.truth[t];
      ASSERT_EQ(e["status"], "converged") << c.name << " " << t << ": " << e.value("message", "");
      auto check = [&](const std::string& what, double est, double truth, double sd) {
        ASSERT_GT(sd, 0) << c.name << " " << what;
        const double z = (est - truth) / sd;
        if (std::abs(z) > std::abs(worst)) worst = z, worst_what = fmt::format("{} seed {}", what, seed);
        EXPECT_LT(std::abs(z), nsig) << c.name << " seed " << seed << " " << what << ": estimate " << est
                                      << ", truth " << truth << ", sd " << sd;
      };
      for (int i = 0; i < 3; ++i) {
        check(fmt::format("{} K{}", t, i), Num(e["scale_factor"][i]), Num(tr["scale_factor"][i]),
              Num(e["scale_factor_sd"][i]));
        check(fmt::format("{} B{}", t, i), Num(e["bias"][i]), Num(tr["session_bias"][i]), Num(e["bias_sd"][i]));
      }
      // Gyros fitted with bias and scale only (known-attitude m6) have none.
      if (c.misalignment && (t == "accel" || e.contains("misalignment"))) {
        ASSERT_TRUE(e.contains("misalignment_sd")) << c.name;
        for (int i = 0; i < 3; ++i)
          for (int j = 0; j < 3; ++j)
            if (i != j)
              check(fmt::format("{} E{}{}", t, i, j), Num(e["misalignment"][i][j]), Num(tr["misalignment"][i][j]),
                    Num(e["misalignment_sd"][i][j]));
      }
    }
  }
  std::printf("%s: %d seeds, bound %.2f sigma, largest |err/sd| %.2f (%s)\n", c.name.c_str(), seeds, nsig,
              std::abs(worst), worst_what.c_str());
}

// Table-based methods get no placement error: their σ leave the table's
// pointing error out by design (it is reported apart, pointing_bias_sd).
const std::string kFog = "--dwell 60 --rate 20";
const std::string kTable = kFog + " --placement-error-deg 0";
constexpr Imu kW = Imu::kWhite, kWnoE = Imu::kWhiteNoMisalignment;
constexpr Imu kP = Imu::kPreset, kPnoE = Imu::kPresetNoMisalignment;

TEST(TruthLoop, NormIterativeRecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"norm_iterative", "-p best6 " + kFog, "paper-fog", kPnoE, "-m norm-iterative"});
}
TEST(TruthLoop, NormLmM6RecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"norm_lm_m6", "-p best6 " + kFog, "paper-fog", kPnoE, "-m norm-lm --model m6"});
}
TEST(TruthLoop, NormLmM9RecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"norm_lm_m9", "-p paper24 " + kFog, "paper-fog", kP, "-m norm-lm --model m9"});
}
TEST(TruthLoop, NormLmM12qRecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"norm_lm_m12q", "-p paper24 " + kFog, "paper-fog", kP, "-m norm-lm --model m12q"});
}
TEST(TruthLoop, TiltAidedRecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"tilt_aided", "-p best6 " + kFog, "paper-fog", kPnoE, "-m tilt-aided"});
}
TEST(TruthLoop, RateTableRecoversTruthWithMisalignmentWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"rate", "-p rate " + kTable, "paper-fog", kP, "-m rate", {"gyro"}, true});
}
TEST(TruthLoop, KnownAttitudeRecoversTruthWithMisalignmentWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"known_attitude", "-p paper24 " + kTable, "paper-fog", kP, "-m known-attitude", {"accel"}, true});
}
TEST(TruthLoop, KnownAttitudeGyroBiasScaleRecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma(
      {"known_attitude_gyro", "-p paper24 " + kTable, "paper-fog", kP, "-m known-attitude -s gyro", {"gyro"}});
}
TEST(TruthLoop, SixPositionRecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"six_position", "-p classic6 " + kTable, "paper-fog", kP, "-m six-position", {"gyro", "accel"}, true});
}
TEST(TruthLoop, Pos24RecoversTruthWithinSigmaOverFiveSeeds) {
  ExpectTruthWithinSigma({"pos24", "-p paper24 " + kTable, "paper-fog", kP, "-m pos24", {"gyro", "accel"}, true});
}
// With a 5" table placement (pointing) error, known to the estimator
// (calibrate --placement-error-deg, docs/known_attitude.md, docs/rate_table.md):
// the reported σ include it, so truth is again within nσ.
const std::string kPlaced = fmt::format("{} --placement-error-deg {:.9f}", kFog, 5.0 / 3600);
const std::string kKnown = fmt::format(" --placement-error-deg {:.9f}", 5.0 / 3600);
TEST(TruthLoop, KnownAttitudeWithAFiveArcsecPlacementErrorKnownToTheEstimatorRecoversTruthWithinSigma) {
  ExpectTruthWithinSigma(
      {"known_attitude_placed", "-p paper24 " + kPlaced, "paper-fog", kP, "-m known-attitude" + kKnown, {"accel"}, true});
}
TEST(TruthLoop, SixPositionWithAFiveArcsecPlacementErrorKnownToTheEstimatorRecoversTruthWithinSigma) {
  ExpectTruthWithinSigma({"six_position_placed", "-p classic6 " + kPlaced, "paper-fog", kP, "-m six-position" + kKnown,
                          {"gyro", "accel"}, true});
}
TEST(TruthLoop, RateTableWithAFiveArcsecPlacementErrorKnownToTheEstimatorRecoversTruthWithinSigma) {
  ExpectTruthWithinSigma({"rate_placed", "-p rate " + kPlaced, "paper-fog", kP, "-m rate" + kKnown, {"gyro"}, true});
}

TEST(TruthLoop, RotationIntegrationRecoversTheGyroScaleFactorsAndBiasesOfAHandSequence) {
  // The gyro map lives in the frame of the calibrated accelerometers (a norm
  // fit knows them up to a rotation): scale factors and biases only.
  ExpectTruthWithinSigma({"rotation_integration", "-p hand-sequence --rate 100", "mems", kP,
                          "-m norm-lm --model m9 --accept-weak-design --gyro-method rotation-integration", {"gyro"}});
}

// `compare --truth`: its truth columns are truth.json's (m6: no frame to
// change), and every error and err/σ column is the one computed from
// result.json and that truth. m9 results are compared in the triangular
// frame the norm fit sees: the columns must agree with compare's own truth.
void ExpectCompareColumns(const Case& c, bool truth_is_raw) {
  const std::string imu = ImuFile(c);
  for (int seed : {1, 2, 3}) {
    const Outcome r = SimulateAndCalibrate(c, seed, imu);
    ASSERT_FALSE(r.result.is_null());
    const auto k = RunCli(fmt::format("compare {0}/result.json --truth {0}/truth.json -q --json {0}/cmp.json", r.dir));
    ASSERT_EQ(k.exit_code, 0) << k.err;
    const json cmp = json::parse(strapcal::ReadFile(r.dir + "/cmp.json"));
    int seen = 0;
    for (const json& ch : cmp["channels"]) {
      const std::string t = ch["sensor"];
      const int i = static_cast<int>(std::string("xyz").find(ch["axis"].get<std::string>()));
      const json& e = r.result[t];
      const double K = Num(e["scale_factor"][i]), B = Num(e["bias"][i]);
      const double Ksd = Num(e["scale_factor_sd"][i]), Bsd = Num(e["bias_sd"][i]);
      const double Kt = Num(ch["truth"]["scale_factor"]), Bt = Num(ch["truth"]["bias_counts"]);
      if (truth_is_raw) {
        EXPECT_NEAR(Kt, Num(r.truth[t]["scale_factor"][i]), 1e-12 * std::abs(Kt)) << t << i;
        EXPECT_NEAR(Bt, Num(r.truth[t]["bias"][i]), 1e-9 * (1 + std::abs(Bt))) << t << i;
      }
      const json& x = ch["estimates"][0];
      EXPECT_NEAR(Num(x["scale_factor"]), K, 1e-12 * std::abs(K));
      EXPECT_NEAR(Num(x["bias_counts"]), B, 1e-12 * (1 + std::abs(B)));
      const double err_ppm = 1e6 * (K - Kt) / Kt;
      EXPECT_NEAR(Num(x["scale_factor_error_ppm"]), err_ppm, 1e-6 * (1 + std::abs(err_ppm))) << t << i;
      // err/σ = error / σ, both relative: equal to |K − Kt|/σ_K up to K/Kt − 1 (< 1e-3 here).
      const double zk = std::abs(K - Kt) / Ksd;
      EXPECT_NEAR(std::abs(Num(x["scale_factor_error_sigma"])), zk, 2e-3 * zk + 1e-12) << t << i;
      EXPECT_EQ(std::signbit(Num(x["scale_factor_error_sigma"])), std::signbit(err_ppm)) << t << i;
      // Bias errors in input units, B/K − Bt/Kt; their σ the bias σ over |K|.
      const double zb = (B / K - Bt / Kt) / (Bsd / std::abs(K));
      EXPECT_NEAR(Num(x["bias_error_sigma"]), zb, 1e-6 * (1 + std::abs(zb))) << t << i;
      ++seen;
    }
    EXPECT_EQ(seen, 6);
  }
}

TEST(TruthLoop, CompareTruthErrorColumnsEqualTheErrorsComputedFromResultAndTruth) {
  ExpectCompareColumns({"compare_m6", "-p best6 " + kFog, "paper-fog", kWnoE, "-m norm-iterative"}, true);
  ExpectCompareColumns({"compare_m9", "-p paper24 " + kFog, "paper-fog", kW, "-m norm-lm --model m9"}, false);
}


// The report's "estimate − truth" charts: the numbers behind each point and
// its error bar equal the error and σ recomputed here from result.json and
// truth.json (scale factor in ppm of |K|, bias as input-equivalent B/K − Bt/Kt
// in deg/h and µg, σ the bias σ over |K|), and the errors are within nσ of
// zero over the seeds, nσ for all the checks.
TEST(TruthLoop, ReportEstimateMinusTruthChartsEqualTheErrorsFromResultAndTruthAndLieWithinSigma) {
  const Case c{"report_truth", "-p best6 " + kFog, "paper-fog", kWnoE, "-m norm-iterative"};
  const std::string imu = ImuFile(c);
  const int seeds = Seeds();
  const double nsig = strapcal::test::SigmaBound(seeds * 2 * 6);
  constexpr double kPi = 3.14159265358979323846;
  const double degph_per_radps = 180.0 / kPi * 3600.0, ug_per_mps2 = 1e6 / 9.80665;
  double worst = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const Outcome r = SimulateAndCalibrate(c, 200 + seed, imu);
    ASSERT_FALSE(r.result.is_null());
    const auto k = RunCli(fmt::format("report {0}/result.json --truth {0}/truth.json -q -o {0}/report.html", r.dir));
    ASSERT_EQ(k.exit_code, 0) << k.err;
    const std::string html = strapcal::ReadFile(r.dir + "/report.html");
    const std::string open = "<script id=\"strapcal-data\" type=\"application/json\">";
    const auto b = html.find(open);
    ASSERT_NE(b, std::string::npos);
    const auto e = html.find("</script>", b);
    const json data = json::parse(html.substr(b + open.size(), e - b - open.size()));
    int charts = 0;
    for (const json& ch : data["charts"]) {
      if (ch["section"] != "estimates") continue;
      const std::string title = ch["title"];
      ASSERT_NE(title.find("estimate - truth"), std::string::npos) << title;
      const std::string t = title.rfind("Gyro", 0) == 0 || title.rfind("gyro", 0) == 0 ? "gyro" : "accel";
      const bool scale = title.find("scale factor") != std::string::npos;
      // data[0] is x, data[1] the one method's points; errors[0] its 1σ bars.
      ASSERT_EQ(ch["data"].size(), 2u) << title;
      const json& y = ch["data"][1];
      const json& bars = ch["errors"][0];
      ASSERT_EQ(y.size(), 3u);
      for (int i = 0; i < 3; ++i) {
        const json& est = r.result[t];
        const json& tr = r.truth[t];
        const double K = Num(est["scale_factor"][i]), Kt = Num(tr["scale_factor"][i]);
        const double B = Num(est["bias"][i]), Bt = Num(tr["session_bias"][i]);
        double err, sd;
        if (scale) {
          err = (std::abs(K) - std::abs(Kt)) / std::abs(Kt) * 1e6;
          sd = Num(est["scale_factor_sd"][i]) / std::abs(K) * 1e6;
        } else {
          const double u = t == "gyro" ? degph_per_radps : ug_per_mps2;
          err = (B / K - Bt / Kt) * u;
          sd = Num(est["bias_sd"][i]) / std::abs(K) * u;
        }
        EXPECT_NEAR(Num(y[i]), err, 1e-9 * (std::abs(err) + sd)) << title << " axis " << i << " seed " << seed;
        EXPECT_NEAR(Num(bars[i]), sd, 1e-9 * sd) << title << " axis " << i;
        const double z = err / sd;
        worst = std::max(worst, std::abs(z));
        EXPECT_LT(std::abs(z), nsig) << title << " axis " << i << " seed " << seed << ": error " << err << ", sd " << sd;
      }
      ++charts;
    }
    EXPECT_EQ(charts, 4) << "gyro and accel, scale factor and bias";
  }
  std::printf("report charts: %d seeds, bound %.2f sigma, largest |err/sd| %.2f\n", seeds, nsig, worst);
}

}  // namespace
