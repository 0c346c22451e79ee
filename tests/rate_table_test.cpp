#include "strapcal/rate_table.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/units.hpp"
#include "trad_test_support.hpp"

using namespace strapcal;
using strapcal::trad_test::Normal;
using strapcal::trad_test::PaperImu;
using strapcal::trad_test::PaperSite;

namespace {

struct RunSpec {
  std::string label;
  const char* start;    // ENU letters of the start attitude
  double rate_degps;    // signed, about Up
  double whole_turns;   // turns inside the window ...
  double lead_in_turns; // ... plus partial turns at constant rate before
  double lead_out_turns;//     and after
};

// Six runs: z, y, x up; ±10 deg/s about the vertical; 2-10 whole turns plus
// partial-turn lead-in and lead-out at constant rate.
std::vector<RunSpec> SixRuns(double rate_degps = 10.0) {
  return {{"z+", "ENU", rate_degps, 3, 0.37, 0.21},  {"z-", "ENU", -rate_degps, 3, 0.52, 0.18},
          {"y+", "NUE", rate_degps, 2, 0.25, 0.61},  {"y-", "NUE", -rate_degps, 5, 0.44, 0.12},
          {"x+", "UNW", rate_degps, 10, 0.33, 0.29}, {"x-", "UNW", -rate_degps, 4, 0.71, 0.05}};
}

struct Synthetic {
  Recording rec;
  std::vector<SessionRotation> runs;
};

// Sample by sample at `fs_hz`: ω_ib^b = C(t)ᵀ ω_ie^n + C0ᵀ a ω, C(t) = R(a, ω t) C0;
// y = truth.Output(ω_ib^b, f^b) + K∘(white noise of density N·√fs).
// Optional coloured noise: a first-order Gauss-Markov rate error of 1σ
// `gm_sigma_radps` (rad/s) and correlation time `gm_tau_s` (s) per axis.
Synthetic Synthesize(const std::vector<RunSpec>& specs, const TriadModel& truth, const Site& site, Normal& rnd,
                     double fs_hz = 100.0, double gm_sigma_radps = 0.0, double gm_tau_s = 1.0) {
  Synthetic s;
  const double dt = 1.0 / fs_hz;
  const Eigen::Vector3d a = Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d sigma = truth.scale_factor.cwiseAbs().cwiseProduct(truth.white_noise_density) * std::sqrt(fs_hz);
  const double phi = std::exp(-dt / gm_tau_s);
  Eigen::Vector3d gm = gm_sigma_radps * rnd.Vec();
  double t = 0.0;
  for (const auto& spec : specs) {
    const double w = spec.rate_degps * units::kDeg;
    const double period = 2 * units::kPi / std::fabs(w);
    const double duration = (spec.whole_turns + spec.lead_in_turns + spec.lead_out_turns) * period;
    const Eigen::Matrix3d c0 = OrientationFromLetters(spec.start);
    SessionRotation r;
    r.label = spec.label;
    r.frame = "nav";
    r.axis = a;
    r.rate_radps = w;
    r.turns = duration / period;
    r.c_b_n_start = c0;
    r.orientation = spec.start;
    r.start_s = t;
    r.end_s = t + duration;
    const std::size_t n = static_cast<std::size_t>(std::floor(duration / dt));
    for (std::size_t k = 0; k < n; ++k) {
      const double tk = r.start_s + static_cast<double>(k) * dt;
      const Eigen::Matrix3d c = RotationAbout(a, w * (tk - r.start_s)) * c0;
      const Eigen::Vector3d omega = c.transpose() * site.EarthRateEnu() + c0.transpose() * a * w;
      const Eigen::Vector3d f = c.transpose() * site.SpecificForceEnu();
      s.rec.t.push_back(tk);
      if (gm_sigma_radps > 0.0) gm = phi * gm + gm_sigma_radps * std::sqrt(1.0 - phi * phi) * rnd.Vec();
      s.rec.gyro.push_back(truth.Output(omega + gm, f) + sigma.cwiseProduct(rnd.Vec()));
      s.rec.accel.push_back(Eigen::Vector3d::Zero());
    }
    s.runs.push_back(r);
    t = r.end_s + 30.0;  // table accelerates, stops, is re-mounted: not recorded
  }
  return s;
}

}  // namespace

TEST(RateTest, RecoversGyroScaleFactorCrossCouplingAndBiasWithinTheSigmaBound) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  double worst = 0.0;
  const double nsig = strapcal::test::SigmaBound(6 * 18);  // 6 seeds, 3 B, 3 K, 6 coupling, 6 E
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    Normal rnd(seed);
    const Synthetic s = Synthesize(SixRuns(), truth, site, rnd);
    const RateTestResult r = RateTestCalibrate(s.rec, s.runs, site);
    const TriadCalibration& c = r.calibration;
    EXPECT_EQ(c.sensor, Sensor::kGyro);
    EXPECT_EQ(c.model, "rate");
    ASSERT_EQ(r.runs.size(), 6u);
    EXPECT_EQ(c.dof, 18 - 12);
    for (int j = 0; j < 3; ++j) {
      const double zb = std::fabs(c.bias(j) - truth.bias(j)) / c.bias_sd(j);
      const double zk = std::fabs(c.scale_factor(j) - truth.scale_factor(j)) / c.scale_factor_sd(j);
      EXPECT_LT(zb, nsig) << "seed " << seed << " axis " << j;
      EXPECT_LT(zk, nsig) << "seed " << seed << " axis " << j;
      worst = std::max({worst, zb, zk});
      for (int i = 0; i < 3; ++i) {
        if (i == j) continue;
        const double k_true = truth.scale_factor(j) * truth.misalignment(j, i);
        const double zc = std::fabs(r.coupling(j, i) - k_true) / r.coupling_sd(j, i);
        const double ze = std::fabs((*c.misalignment)(j, i) - truth.misalignment(j, i)) / (*c.misalignment_sd)(j, i);
        EXPECT_LT(zc, nsig) << "seed " << seed << " K_" << j << i;
        EXPECT_LT(ze, nsig) << "seed " << seed << " E_" << j << i;
        worst = std::max({worst, zc, ze});
      }
    }
    if (seed == 1) {
      std::printf("[ figures ] rate test (ARW 0.002 deg/rt-h, 10 deg/s, 100 Hz): sd(K)/K %.3f %.3f %.3f ppm, "
                  "errors %.3f %.3f %.3f ppm; sd(E_xy) %.4f arcsec, error %.4f arcsec; sd(B) %.4f deg/h, error "
                  "%.4f deg/h; %s\n",
                  c.scale_factor_sd(0) / std::fabs(c.scale_factor(0)) / units::kPpm,
                  c.scale_factor_sd(1) / std::fabs(c.scale_factor(1)) / units::kPpm,
                  c.scale_factor_sd(2) / std::fabs(c.scale_factor(2)) / units::kPpm,
                  (c.scale_factor(0) / truth.scale_factor(0) - 1) / units::kPpm,
                  (c.scale_factor(1) / truth.scale_factor(1) - 1) / units::kPpm,
                  (c.scale_factor(2) / truth.scale_factor(2) - 1) / units::kPpm,
                  (*c.misalignment_sd)(0, 1) / units::kArcsec,
                  ((*c.misalignment)(0, 1) - truth.misalignment(0, 1)) / units::kArcsec,
                  units::RadpsToDegph(c.bias_sd(0) / std::fabs(c.scale_factor(0))),
                  units::RadpsToDegph((c.bias(0) - truth.bias(0)) / std::fabs(c.scale_factor(0))),
                  r.BriefReport().c_str());
      // Noise-only prediction ARW/(ω_r √(2T)) per run pair, docs/theory.md §8.3 eq. (37).
      const double T = 3 * 36.0;  // z runs: 3 whole turns each way
      const double pred = 0.002 * units::kDegPerSqrtHour / (10 * units::kDeg * std::sqrt(2 * T));
      EXPECT_NEAR(c.scale_factor_sd(2) / std::fabs(c.scale_factor(2)), pred, 0.4 * pred);
    }
  }
  std::printf("[ figures ] rate test: worst |error|/sigma over 6 seeds and 24 parameters = %.2f\n", worst);
}

TEST(RateTest, AveragesOverTheLongestWholeTurnSpanSoTheHorizontalEarthRateCancels) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  Normal rnd(11);
  const Synthetic s = Synthesize(SixRuns(), truth, site, rnd);
  const RateTestResult r = RateTestCalibrate(s.rec, s.runs, site);
  const auto& z = r.runs[0];  // "z+": 3 whole turns inside 3.58 turns
  EXPECT_EQ(z.whole_turns, 3.0);
  EXPECT_EQ(z.n_samples, 3u * 3600u);
  EXPECT_NEAR(z.span_end_s - z.span_start_s, 3 * 36.0, 1e-9);
  // The whole-window mean of the horizontal x gyro carries a part-turn of
  // Earth rate; the whole-turn mean does not.
  const std::size_t i0 = s.rec.LowerIndex(s.runs[0].start_s), i1 = s.rec.LowerIndex(s.runs[0].end_s);
  double naive = 0.0;
  for (std::size_t k = i0; k < i1; ++k) naive += s.rec.gyro[k].x() / static_cast<double>(i1 - i0);
  const double expected = truth.bias.x() + truth.scale_factor.x() * (z.mean_input.x() + truth.misalignment(0, 2) * z.mean_input.z());
  EXPECT_LT(std::fabs(z.mean_output.x() - expected), strapcal::test::SigmaBound(1) * z.sem.x());
  EXPECT_GT(std::fabs(naive - expected), 20 * z.sem.x());
  std::printf("[ figures ] z+ x-gyro mean vs truth: whole turns %.3f sigma, whole window %.1f sigma\n",
              std::fabs(z.mean_output.x() - expected) / z.sem.x(), std::fabs(naive - expected) / z.sem.x());
}

TEST(RateTest, HandlesARateThatIsNotCommensurateWithTheSampleRate) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  const double nsig = strapcal::test::SigmaBound(5 * 6);
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    Normal rnd(100 + seed);
    const Synthetic s = Synthesize(SixRuns(9.7), truth, site, rnd, 137.0);
    const RateTestResult r = RateTestCalibrate(s.rec, s.runs, site);
    for (int j = 0; j < 3; ++j) {
      EXPECT_LT(std::fabs(r.calibration.scale_factor(j) - truth.scale_factor(j)), nsig * r.calibration.scale_factor_sd(j));
      EXPECT_LT(std::fabs(r.calibration.bias(j) - truth.bias(j)), nsig * r.calibration.bias_sd(j));
    }
  }
}

// Monte Carlo: the reported 1σ is the actual scatter, with white noise and
// with strong coloured (Gauss-Markov, 2 s) noise that sd/√n would miss.
TEST(RateTest, ReportedSigmaMatchesTheMonteCarloScatterWithWhiteAndColouredNoise) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  const int trials = 30;
  for (double gm_degph : {0.0, 0.12}) {
    Eigen::Vector3d ms_k = Eigen::Vector3d::Zero(), ms_b = Eigen::Vector3d::Zero();
    Eigen::Vector3d sd_k = Eigen::Vector3d::Zero(), sd_b = Eigen::Vector3d::Zero();
    double white_over_batch = 0.0;
    for (int t = 0; t < trials; ++t) {
      Normal rnd(500 + t);
      const Synthetic s = Synthesize(SixRuns(), truth, site, rnd, 100.0, units::DegphToRadps(gm_degph), 2.0);
      const RateTestResult r = RateTestCalibrate(s.rec, s.runs, site);
      ms_k += (r.calibration.scale_factor - truth.scale_factor).cwiseAbs2() / trials;
      ms_b += (r.calibration.bias - truth.bias).cwiseAbs2() / trials;
      sd_k += r.calibration.scale_factor_sd.cwiseAbs2() / trials;
      sd_b += r.calibration.bias_sd.cwiseAbs2() / trials;
      const double white = truth.scale_factor.cwiseAbs()(2) * truth.white_noise_density(2) /
                           std::sqrt(static_cast<double>(r.runs[0].n_samples) / 100.0);
      white_over_batch += white / r.runs[0].sem(2) / trials;
    }
    const Eigen::Vector3d rk = ms_k.cwiseSqrt().cwiseQuotient(sd_k.cwiseSqrt());
    const Eigen::Vector3d rb = ms_b.cwiseSqrt().cwiseQuotient(sd_b.cwiseSqrt());
    std::printf("[ figures ] rate test, GM %.2f deg/h: rms error / rms reported sigma: K %.2f %.2f %.2f, B %.2f %.2f "
                "%.2f; white-noise SEM / batch-means SEM %.2f\n",
                gm_degph, rk(0), rk(1), rk(2), rb(0), rb(1), rb(2), white_over_batch);
    for (int j = 0; j < 3; ++j) {
      EXPECT_GT(rk(j), 0.65) << gm_degph;
      EXPECT_LT(rk(j), 1.35) << gm_degph;
      EXPECT_GT(rb(j), 0.65) << gm_degph;
      EXPECT_LT(rb(j), 1.35) << gm_degph;
    }
    if (gm_degph > 0) EXPECT_LT(white_over_batch, 0.6);  // sd/√n would understate by ≥ 1.7×
  }
}

TEST(RateTest, ThrowsNamingTheRunWhenARunHoldsNoWholeTurn) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  Normal rnd(1);
  auto specs = SixRuns();
  specs[2] = {"y+", "NUE", 10.0, 0, 0.3, 0.25};  // 0.55 turn
  const Synthetic s = Synthesize(specs, truth, site, rnd);
  try {
    RateTestCalibrate(s.rec, s.runs, site);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "rate test: run \"y+\": the constant-rate window of 19.800 s at 10 deg/s holds 0.550 "
                           "turn; need at least one whole turn (36.000 s)");
  }
}

TEST(RateTest, ThrowsWhenNoRunHasTheBodyXAxisUp) {
  const Site site = PaperSite();
  Normal rnd(1);
  auto specs = SixRuns();
  specs.resize(4);
  const Synthetic s = Synthesize(specs, PaperImu().gyro, site, rnd);
  try {
    RateTestCalibrate(s.rec, s.runs, site);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "rate test: no run with the body x axis along the rotation axis (0 x, 2 y, 2 z runs); "
                           "the rate test needs runs at +w and -w with each body axis up in turn");
  }
}

TEST(RateTest, ThrowsWhenBothRunsOfAnAxisTurnTheSameWay) {
  const Site site = PaperSite();
  Normal rnd(1);
  auto specs = SixRuns();
  specs[5].rate_degps = 10.0;
  const Synthetic s = Synthesize(specs, PaperImu().gyro, site, rnd);
  try {
    RateTestCalibrate(s.rec, s.runs, site);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "rate test: the runs with the body x axis up (\"x+\", \"x-\") all have the same rate; "
                           "need runs at +w and -w");
  }
}

TEST(RateTest, ThrowsWhenNoBodyAxisIsAlongTheRotationAxis) {
  const Site site = PaperSite();
  Normal rnd(1);
  const Synthetic s = Synthesize(SixRuns(), PaperImu().gyro, site, rnd);
  auto runs = s.runs;
  runs[3].c_b_n_start = RotationAbout(Eigen::Vector3d::UnitX(), 5 * units::kDeg) * *runs[3].c_b_n_start;
  try {
    RateTestCalibrate(s.rec, runs, site);
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "rate test: run \"y-\": no body axis within 2 deg of the rotation axis (closest: y at 5.00 deg)");
  }
}

TEST(RateTest, DownPointingAxisRunsGiveTheSameScaleFactor) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  Normal rnd(5);
  auto specs = SixRuns();
  specs[0].start = "WND";  // z down
  specs[1].start = "WND";
  const Synthetic s = Synthesize(specs, truth, site, rnd);
  const RateTestResult r = RateTestCalibrate(s.rec, s.runs, site);
  EXPECT_EQ(r.runs[0].up_axis, 2);
  EXPECT_EQ(r.runs[0].up_sign, -1.0);
  for (int j = 0; j < 3; ++j)
    EXPECT_LT(std::fabs(r.calibration.scale_factor(j) - truth.scale_factor(j)),
              strapcal::test::SigmaBound(3) * r.calibration.scale_factor_sd(j));
}

TEST(RateRunsFromSession, KeepsTheRotationsAboutTheVertical) {
  Session session;
  SessionRotation v, h, b;
  v.label = "vertical";
  v.axis = Eigen::Vector3d::UnitZ();
  h.label = "horizontal";
  h.axis = Eigen::Vector3d::UnitY();
  b.label = "body-x-up";
  b.frame = "body";
  b.axis = Eigen::Vector3d::UnitX();
  b.c_b_n_start = OrientationFromLetters("UNW");
  session.rotations = {v, h, b};
  const auto runs = RateRunsFromSession(session);
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].label, "vertical");
  EXPECT_EQ(runs[1].label, "body-x-up");
  session.rotations = {h};
  EXPECT_THROW(RateRunsFromSession(session), Error);
}

TEST(RateTestOptions, DefaultsAreValidAndOneBatchIsRejected) {
  RateTestOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.batches = 1;
  EXPECT_EQ(o.Validate(), "invalid option: batches = 1 (1); expected >= 2");
}
