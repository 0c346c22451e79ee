#include "strapcal/systematic.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "../bench/systematic_support.hpp"
#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
using namespace strapcal::sys_study;

namespace {

SystematicResult CalibrateRun(const SimRun& run, SystematicOptions o = {}) {
  o.samples = run.truth.output;
  return SystematicCalibrate(run.rec, RestsFromSession(run.session, run.rec, o.samples), run.session.site.value(),
                             run.session.nominal.value(), o);
}

// Largest |estimate - truth| / sigma over the terms; prints the terms beyond `show`.
double MaxZ(const SystematicResult& res, const SimulationTruth& truth, double show, const std::string& what) {
  const auto t = TruthTerms(res, truth);
  double z = 0;
  for (const auto& term : res.terms) {
    const double zi = (term.value - t.at(term.name)) / term.sd;
    if (std::abs(zi) > show) std::printf("  %s: %s z = %+.2f\n", what.c_str(), term.name.c_str(), zi);
    z = std::max(z, std::abs(zi));
  }
  return z;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    if (std::getenv("STRAPCAL_SHOW_MESSAGES")) std::printf("message: %s\n", e.what());
    EXPECT_EQ(e.code(), ExitCode::kBadData) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no Error thrown";
  return "";
}

}  // namespace

TEST(Systematic, RecoversEveryTermOfNavAndTacticalFogOnSys19AndHandSequenceWithinTheBoundForTheNumberOfChecks) {
  const int seeds = 3;
  struct Case {
    const char* imu;
    const char* proc;
  };
  const Case cases[] = {{"nav-fog", "sys19"}, {"nav-fog", "hand-sequence"}, {"tactical-fog", "sys19"},
                        {"tactical-fog", "hand-sequence"}};
  const int checks = 4 * seeds * 21;
  const double bound = BonferroniBound(checks);  // 3.5 at least; total false alarm 1e-3
  int beyond35 = 0;
  double worst = 0;
  for (const Case& c : cases)
    for (int s = 1; s <= seeds; ++s) {
      const SimRun run = Simulated(c.imu, c.proc, 100 + s, SampleOutput::kIncrements);
      const SystematicResult res = CalibrateRun(run);
      ASSERT_EQ(res.terms.size(), 21u);
      EXPECT_TRUE(res.converged) << res.termination;
      EXPECT_FALSE(res.model_rejected) << res.BriefReport();
      const std::string what = fmt::format("{} {} seed {}", c.imu, c.proc, 100 + s);
      const double z = MaxZ(res, run.truth, 3.5, what);
      EXPECT_LT(z, bound) << what;
      worst = std::max(worst, z);
      const auto t = TruthTerms(res, run.truth);
      for (const auto& term : res.terms) beyond35 += std::abs(term.value - t.at(term.name)) > 3.5 * term.sd;
      if (s == 1) std::printf("[ figures ] %s on %s: %s (%.2f s)\n", c.imu, c.proc, res.BriefReport().c_str(), res.seconds);
    }
  std::printf("[ figures ] %d checks: largest |error|/sigma %.2f (bound %.2f), %d beyond 3.5\n", checks, worst, bound,
              beyond35);
}

TEST(Systematic, MonteCarloSpreadMatchesTheReportedSigmaWithinBoundsFromTheNumberOfTrials) {
  // N trials per case. Per case, s = sum over trials and terms of (error/sigma)^2
  // is chi-square with N * 21 dof if sigma is right and the terms independent;
  // they are correlated, so the bounds use half that many dof (wider).
  const int N = 6;
  const char* imus[] = {"nav-fog", "tactical-fog"};
  const char* procs[] = {"sys19", "hand-sequence"};
  const double alpha = 1e-3 / 4;
  const double dof = N * 21 / 2.0;
  const double lo = std::sqrt(Chi2Quantile(alpha / 2, dof) / dof), hi = std::sqrt(Chi2Quantile(1 - alpha / 2, dof) / dof);
  for (const char* imu : imus)
    for (const char* proc : procs) {
      MonteCarlo mc;
      double sum_z2 = 0;
      for (int s = 1; s <= N; ++s) {
        const SimRun run = Simulated(imu, proc, 500 + s, SampleOutput::kIncrements);
        const SystematicResult res = CalibrateRun(run);
        const auto t = TruthTerms(res, run.truth);
        mc.Add(res, t, 3.5);
        for (const auto& term : res.terms) sum_z2 += std::pow((term.value - t.at(term.name)) / term.sd, 2);
      }
      const double ratio = std::sqrt(sum_z2 / (N * 21.0));
      double rmin = 1e9, rmax = 0;
      for (std::size_t i = 0; i < mc.names.size(); ++i) {
        rmin = std::min(rmin, mc.Ratio(i));
        rmax = std::max(rmax, mc.Ratio(i));
      }
      std::printf("[ figures ] %s on %s, %d trials: rms(error/sigma) %.3f (bounds %.3f to %.3f); per term %.2f to %.2f\n",
                  imu, proc, N, ratio, lo, hi, rmin, rmax);
      EXPECT_GT(ratio, lo) << imu << " " << proc;
      EXPECT_LT(ratio, hi) << imu << " " << proc;
    }
}

TEST(Systematic, CalibratesFromInstantaneousRateSamplesToo) {
  const SimRun run = Simulated("nav-fog", "sys19", 7, SampleOutput::kRates);
  const SystematicResult res = CalibrateRun(run);
  EXPECT_TRUE(res.converged);
  EXPECT_LT(MaxZ(res, run.truth, 3.5, "rates"), BonferroniBound(21));
  EXPECT_FALSE(res.model_rejected) << res.BriefReport();
}

TEST(Systematic, EstimatesAccelerometerSecondOrderTermsWhenAsked) {
  SimRun run;
  run.imu = MakeImuPreset("nav-fog", 9);
  const double ug_g2 = 1e-6 / units::kStandardGravity;  // 1 ug/g^2 in 1/(m/s^2)
  run.imu.truth.accel.second_order = Eigen::Vector3d(30, -20, 45) * ug_g2;
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions so;
  so.seed = 9;
  so.output = SampleOutput::kIncrements;
  run.session = Simulate(run.imu, ProcedurePreset("sys19", site.latitude_deg), site, so,
                         [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                           run.rec.t.push_back(t);
                           run.rec.gyro.push_back(g);
                           run.rec.accel.push_back(a);
                         },
                         &run.truth);
  SystematicOptions o;
  o.second_order = true;
  const SystematicResult res = CalibrateRun(run, o);
  ASSERT_EQ(res.terms.size(), 24u);
  EXPECT_LT(MaxZ(res, run.truth, 3.5, "second order"), BonferroniBound(24));
  const int k = res.TermIndex("accel_second_order_z");
  ASSERT_GE(k, 0);
  std::printf("[ figures ] K2 z: %.2f +- %.2f ug/g^2 (truth 45)\n", res.terms[k].value / ug_g2, res.terms[k].sd / ug_g2);
  EXPECT_LT(res.terms[k].sd / ug_g2, 15.0);  // the 19 rests see K2 well below its 45 ug/g^2
}

TEST(Systematic, TheGyrosCanDefineTheBodyFrameInstead) {
  const SimRun run = Simulated("nav-fog", "hand-sequence", 11, SampleOutput::kIncrements);
  SystematicOptions o;
  o.frame = SystematicFrame::kGyros;
  const SystematicResult res = CalibrateRun(run, o);
  EXPECT_EQ(res.frame, SystematicFrame::kGyros);
  EXPECT_GE(res.TermIndex("gyro_misalignment_zy"), 0);
  EXPECT_LT(res.TermIndex("gyro_misalignment_xy"), 0);
  EXPECT_GE(res.TermIndex("accel_misalignment_xy"), 0);
  EXPECT_LT(MaxZ(res, run.truth, 3.5, "gyro frame"), BonferroniBound(21));
}

TEST(Systematic, FrameEquivalentKeepsTheRelationOfTheTriadsAndMakesTheFrameTriadLowerTriangular) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    const ImuModel m = MakeImuPreset(seed % 2 ? "mems" : "tactical-fog", seed).truth;
    for (SystematicFrame f : {SystematicFrame::kAccelerometers, SystematicFrame::kGyros}) {
      const ImuModel e = SystematicFrameEquivalent(m, f);
      auto M = [](const TriadModel& t) {
        return Eigen::Matrix3d(t.scale_factor.asDiagonal() * (Eigen::Matrix3d::Identity() + t.misalignment));
      };
      const TriadModel& def = f == SystematicFrame::kAccelerometers ? e.accel : e.gyro;
      EXPECT_EQ(def.misalignment(0, 1), 0.0);
      EXPECT_EQ(def.misalignment(0, 2), 0.0);
      EXPECT_EQ(def.misalignment(1, 2), 0.0);
      for (const TriadModel* t : {&e.gyro, &e.accel})
        for (int i = 0; i < 3; ++i) EXPECT_EQ(t->misalignment(i, i), 0.0);
      // The frame turns both triads alike: M' = M R, so M M^T and M_g M_a^-1 are kept.
      const double scale = M(m.accel).norm() * M(m.accel).norm();
      EXPECT_LT((M(e.accel) * M(e.accel).transpose() - M(m.accel) * M(m.accel).transpose()).norm(), 1e-12 * scale);
      const Eigen::Matrix3d rel = M(m.gyro) * M(m.accel).inverse(), rel_e = M(e.gyro) * M(e.accel).inverse();
      EXPECT_LT((rel - rel_e).norm(), 1e-12 * rel.norm());
      EXPECT_EQ(e.gyro.bias, m.gyro.bias);
      EXPECT_EQ(e.accel.bias, m.accel.bias);
      for (int i = 0; i < 3; ++i) EXPECT_GT(e.accel.scale_factor(i) * m.accel.scale_factor(i), 0.0);
    }
  }
}

TEST(Systematic, TraceShowsTheSigmaOfEachTermFallingAlongTheSequence) {
  const SimRun run = Simulated("tactical-fog", "sys19", 3, SampleOutput::kIncrements);
  const SystematicResult res = CalibrateRun(run);
  ASSERT_GT(res.trace_t_s.size(), 100u);
  ASSERT_EQ(res.trace_sd.rows(), static_cast<Eigen::Index>(res.trace_t_s.size()));
  ASSERT_EQ(res.trace_sd.cols(), 21);
  for (std::size_t i = 0; i < res.terms.size(); ++i) {
    const Eigen::VectorXd c = res.trace_sd.col(static_cast<Eigen::Index>(i));
    EXPECT_NEAR(c(c.size() - 1), res.terms[i].sd, 1e-9 * res.terms[i].sd) << res.terms[i].name;
    EXPECT_LT(c(c.size() - 1), 0.1 * res.terms[i].prior_sd) << res.terms[i].name;
    if (res.terms[i].name.find("bias") == std::string::npos)  // constant terms: never up
      for (Eigen::Index k = 1; k < c.size(); ++k) EXPECT_LE(c(k), c(k - 1) * (1 + 1e-9)) << res.terms[i].name;
  }
  const auto j = nlohmann::json::parse(res.TraceToJson());
  EXPECT_EQ(j["t_s"].size(), res.trace_t_s.size());
  EXPECT_EQ(j["terms"][0], "gyro_bias_x");
  EXPECT_EQ(j["sd"].size(), res.trace_t_s.size());
  EXPECT_NE(res.FullReport().find("gyro_misalignment_xy"), std::string::npos);
}

TEST(Systematic, ConvertsToACalibrationResultInCountsThatRoundTripsThroughJson) {
  const SimRun run = Simulated("nav-fog", "sys19", 4, SampleOutput::kIncrements);
  const SystematicResult res = CalibrateRun(run);
  const CalibrationResult c = res.ToCalibrationResult(run.session.site.value(), "sim");
  ASSERT_TRUE(c.gyro && c.accel);
  EXPECT_EQ(c.method, "systematic");
  const ImuModel truth = SystematicFrameEquivalent(run.truth.imu, res.frame);
  for (int i = 0; i < 3; ++i) {
    // counts: K within a few sigma of truth, B of the session bias
    EXPECT_LT(std::abs(c.gyro->scale_factor(i) - truth.gyro.scale_factor(i)), 4.5 * c.gyro->scale_factor_sd(i));
    EXPECT_LT(std::abs(c.gyro->bias(i) - run.truth.gyro_session_bias(i)), 4.5 * c.gyro->bias_sd(i));
    EXPECT_LT(std::abs(c.accel->bias(i) - run.truth.accel_session_bias(i)), 4.5 * c.accel->bias_sd(i));
  }
  ASSERT_TRUE(c.accel->misalignment);
  EXPECT_EQ((*c.accel->misalignment)(0, 1), 0.0);
  EXPECT_EQ(c.gyro->covariance.rows(), 12);
  EXPECT_NEAR(std::sqrt(c.gyro->covariance(0, 0)), c.gyro->bias_sd(0), 1e-9 * c.gyro->bias_sd(0));
  EXPECT_EQ(c.gyro->residuals.size(), 19u);
  const CalibrationResult back = CalibrationFromJson(ToJson(c), "mem");
  ASSERT_TRUE(back.gyro);
  EXPECT_NEAR(back.gyro->scale_factor(2), c.gyro->scale_factor(2), 1e-9 * std::abs(c.gyro->scale_factor(2)));
  EXPECT_NEAR(back.accel->bias_sd(1), c.accel->bias_sd(1), 1e-9 * c.accel->bias_sd(1));
}

TEST(Systematic, RefusesARecordingThatIsNeverAtRest) {
  const SimRun run = Simulated("nav-fog", "sys19", 1, SampleOutput::kIncrements);
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  const std::string m = ErrorOf([&] { SystematicCalibrate(run.rec, {}, run.session.site.value(), run.session.nominal.value(), o); });
  EXPECT_NE(m.find("no rest"), std::string::npos) << m;
  // Rests too short to use.
  std::vector<RestWindow> tiny = {{"a", 10, 20}, {"b", 30, 40}};
  const std::string m2 = ErrorOf([&] { SystematicCalibrate(run.rec, tiny, run.session.site.value(), run.session.nominal.value(), o); });
  EXPECT_NE(m2.find("never at rest long enough"), std::string::npos) << m2;
}

TEST(Systematic, NamesARestDuringWhichTheImuTurned) {
  const SimRun run = Simulated("tactical-fog", "hand-sequence", 1, SampleOutput::kIncrements);
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  auto rests = RestsFromSession(run.session, run.rec, o.samples);
  // Rest 5 now also covers the turn before it.
  rests[5].i0 = rests[4].i1 + 10;
  const std::string m = ErrorOf([&] { SystematicCalibrate(run.rec, rests, run.session.site.value(), run.session.nominal.value(), o); });
  EXPECT_NE(m.find("rest \"" + rests[5].label + "\""), std::string::npos) << m;
  EXPECT_NE(m.find("is not at rest"), std::string::npos) << m;
}

TEST(Systematic, RefusesAWrongSiteLatitudeNamingIt) {
  const SimRun run = Simulated("nav-fog", "sys19", 2, SampleOutput::kIncrements);
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  const auto rests = RestsFromSession(run.session, run.rec, o.samples);
  for (double lat : {30.0, 41.88, -43.88}) {
    const Site wrong = Site::At(lat, 220.0, run.session.site.value().gravity_mps2);
    const std::string m = ErrorOf([&] { SystematicCalibrate(run.rec, rests, wrong, run.session.nominal.value(), o); });
    EXPECT_NE(m.find(fmt::format("site latitude {:.4f} deg disagrees", lat)), std::string::npos) << m;
    EXPECT_NE(m.find("43.8"), std::string::npos) << m;  // what the rests say
  }
  const SystematicResult ok = SystematicCalibrate(run.rec, rests, run.session.site.value(), run.session.nominal.value(), o);
  EXPECT_NEAR(ok.latitude_from_rests_deg, 43.88, 5 * ok.latitude_from_rests_sd_deg);
  std::printf("[ figures ] latitude from the rests: %.4f +- %.4f deg\n", ok.latitude_from_rests_deg,
              ok.latitude_from_rests_sd_deg);
}

TEST(Systematic, NamesTheTermsASequenceWithTooFewRotationsCannotDetermine) {
  // Turns about body z only: nothing turns about x or y.
  Procedure p{"z-only", {}};
  ProcedureStep s;
  s.label = "UEN";
  s.c_b_n = OrientationFromLetters("UEN");
  s.duration_s = 60;
  p.steps.push_back(s);
  for (int i = 0; i < 8; ++i) {
    ProcedureTurn t;
    t.frame = "body";
    t.axis = Eigen::Vector3d::UnitZ();
    t.angle_rad = units::DegToRad(i < 4 ? 90 : -90);
    t.duration_s = 9;
    ProcedureStep st;
    st.c_b_n = RotateAboutBodyAxis(p.steps.back().c_b_n, t.axis, t.angle_rad);
    st.turn = t;
    st.duration_s = 20;
    st.label = fmt::format("p{:02d}", i + 2);
    p.steps.push_back(st);
  }
  const ImuPreset imu = MakeImuPreset("nav-fog", 1);
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions so;
  so.output = SampleOutput::kIncrements;
  Recording rec;
  const Session session = Simulate(imu, p, site, so,
                                   [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                                     rec.t.push_back(t);
                                     rec.gyro.push_back(g);
                                     rec.accel.push_back(a);
                                   },
                                   nullptr);
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  const std::string m = ErrorOf(
      [&] { SystematicCalibrate(rec, RestsFromSession(session, rec, o.samples), site, session.nominal.value(), o); });
  EXPECT_NE(m.find("does not determine"), std::string::npos) << m;
  EXPECT_NE(m.find("gyro_scale_factor_x"), std::string::npos) << m;
  EXPECT_NE(m.find("a rotation about body x"), std::string::npos) << m;
  EXPECT_EQ(m.find("gyro_scale_factor_z"), std::string::npos) << m;  // that one the z turns see
  // Lever arms: the z turns see the x-y components (centripetal and tangential), not the z ones.
  o.lever_arms = true;
  const std::string ml = ErrorOf(
      [&] { SystematicCalibrate(rec, RestsFromSession(session, rec, o.samples), site, session.nominal.value(), o); });
  EXPECT_NE(ml.find("accel_lever_arm_x_z (1-sigma"), std::string::npos) << ml;
  EXPECT_NE(ml.find("it needs turns about two body axes or more"), std::string::npos) << ml;
}

TEST(Systematic, RefusesBadRestsAPriorWithoutNoiseAndBadOptions) {
  const SimRun run = Simulated("nav-fog", "sys19", 1, SampleOutput::kIncrements);
  SystematicOptions o;
  o.samples = SampleOutput::kIncrements;
  auto rests = RestsFromSession(run.session, run.rec, o.samples);
  auto bad = rests;
  bad[3].i1 = run.rec.size() + 5;
  EXPECT_NE(ErrorOf([&] { SystematicCalibrate(run.rec, bad, run.session.site.value(), run.session.nominal.value(), o); })
                .find("outside the recording"),
            std::string::npos);
  bad = rests;
  std::swap(bad[2], bad[3]);
  EXPECT_NE(ErrorOf([&] { SystematicCalibrate(run.rec, bad, run.session.site.value(), run.session.nominal.value(), o); })
                .find("in time order"),
            std::string::npos);
  ImuModel no_noise = run.session.nominal.value();
  no_noise.accel.white_noise_density.setZero();
  const std::string m = ErrorOf([&] { SystematicCalibrate(run.rec, rests, run.session.site.value(), no_noise, o); });
  EXPECT_NE(m.find("no white noise for accel x"), std::string::npos) << m;
  SystematicOptions bo;
  bo.zupt_interval_s = 0;
  EXPECT_EQ(bo.Validate(), "invalid option: zupt_interval_s = 0 (s); expected > 0");
  EXPECT_THROW(SystematicCalibrate(run.rec, rests, run.session.site.value(), run.session.nominal.value(), bo), UsageError);
  bo = {};
  bo.max_passes = 0;
  EXPECT_EQ(bo.Validate(), "invalid option: max_passes = 0 (1); expected >= 1");
  EXPECT_EQ(SystematicOptions{}.Validate(), "");
  EXPECT_EQ(ParseSystematicFrame("gyros"), SystematicFrame::kGyros);
  EXPECT_THROW(ParseSystematicFrame("table"), UsageError);
}

TEST(Systematic, ReportsProgressOfEachPass) {
  const SimRun run = Simulated("nav-fog", "hand-sequence", 2, SampleOutput::kIncrements);
  SystematicOptions o;
  int calls = 0, last_pass = 0;
  double last = 0;
  o.progress = [&](int pass, double f) {
    ++calls;
    last_pass = pass;
    last = f;
    EXPECT_GE(f, 0.0);
    EXPECT_LE(f, 1.0);
  };
  const SystematicResult res = CalibrateRun(run, o);
  EXPECT_GT(calls, 50);
  EXPECT_EQ(last_pass, res.passes);
  EXPECT_GT(last, 0.9);
}

TEST(Strapdown, KeepsTheAttitudeAndVelocityOfAnIdealImuThroughTheHandSequence) {
  ImuPreset ideal;  // unit scale factor, no bias, no noise: outputs in rad and m/s
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions o;
  o.output = SampleOutput::kIncrements;
  Recording rec;
  SimulationTruth tr;
  const Session s = Simulate(ideal, ProcedurePreset("hand-sequence", site.latitude_deg), site, o,
                             [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                               rec.t.push_back(t);
                               rec.gyro.push_back(g);
                               rec.accel.push_back(a);
                             },
                             &tr);
  Strapdown nav(site, tr.c_b_n_true[0]);
  std::size_t p = 1;
  double worst_att = 0, worst_v = 0;
  for (std::size_t k = 1; k < rec.size(); ++k) {
    nav.Update(rec.gyro[k], rec.accel[k], rec.t[k] - rec.t[k - 1]);
    if (p < s.positions.size() && rec.t[k] >= s.positions[p].end_s - 1e-9) {
      const Eigen::AngleAxisd e(Eigen::Matrix3d(nav.c_b_n() * tr.c_b_n_true[p].transpose()));
      worst_att = std::max(worst_att, e.angle());
      worst_v = std::max(worst_v, nav.velocity().norm());
      ++p;
    }
  }
  EXPECT_EQ(p, s.positions.size());
  std::printf("[ figures ] ideal IMU, hand-sequence, 200 Hz increments: attitude error %.2g arcsec, velocity %.2g m/s\n",
              worst_att / units::kArcsec, worst_v);
  EXPECT_LT(worst_att, 0.01 * units::kArcsec);  // wobble, lift, irregular rate: coning is right
  EXPECT_LT(worst_v, 1e-4);                     // sculling too (ZUPT noise is 1e-4 m/s)
}

TEST(Strapdown, CoarseAlignmentFindsTheAttitudeFromGravityAndTheEarthRate) {
  const Site site = Site::At(-33.9, 10.0);
  const Eigen::Matrix3d c = OrientationFromEuler(0.7, 0.2, -0.4);
  const Eigen::Matrix3d a =
      CoarseAlignment(c.transpose() * site.EarthRateEnu(), c.transpose() * site.SpecificForceEnu());
  EXPECT_LT((a - c).norm(), 1e-12);
  EXPECT_THROW(CoarseAlignment(Eigen::Vector3d::UnitX(), Eigen::Vector3d::Zero()), Error);
}

TEST(Systematic, EstimatesTheInnerLeverArmsOnSys19WithinTheBoundAndWithoutThoseStatesTheModelCheckShowsThem) {
  // Typical size effect of each preset (TypicalAccelLeverArms), sys19's 10 deg/s
  // turns about all three axes. Every term, lever arms included, within the
  // bound of truth. Where the lever arms stand out of their 1-sigma (some
  // component beyond 5 sigma: nav-fog's 25-35 mm against 0.9 mm), the same
  // data without the lever-arm states fail the chi2 check of the innovations
  // (or put a term beyond the bound); tactical-fog's 10-20 mm against its
  // 6-9 mm are within its noise, and there leaving them out is not seen.
  struct Case {
    const char* imu;
    std::uint64_t seed;
  };
  const Case cases[] = {{"nav-fog", 301}, {"nav-fog", 302}, {"tactical-fog", 303}, {"tactical-fog", 304}};
  const int terms = 27;
  const double bound = test::SigmaBound(4 * terms);
  double worst = 0;
  int shown = 0;  // cases whose lever arms stand out, where leaving them out must show
  for (const Case& c : cases) {
    const SimRun run =
        Simulated(c.imu, "sys19", c.seed, SampleOutput::kIncrements, 200, TypicalAccelLeverArms(c.imu));
    SystematicOptions o;
    o.lever_arms = true;
    const SystematicResult res = CalibrateRun(run, o);
    const std::string what = fmt::format("{} seed {} with lever arms", c.imu, c.seed);
    ASSERT_EQ(res.terms.size(), static_cast<std::size_t>(terms)) << what;
    EXPECT_TRUE(res.converged) << what << ": " << res.termination;
    EXPECT_FALSE(res.model_rejected) << what << ": " << res.BriefReport();
    const double z = MaxZ(res, run.truth, 3.0, what);
    EXPECT_LT(z, bound) << what;
    worst = std::max(worst, z);
    const auto truth = TruthTerms(res, run.truth);
    double lever_z = 0;  // largest |true lever arm| / its 1-sigma
    for (const auto& t : res.terms)
      if (t.name.rfind("accel_lever_arm", 0) == 0) lever_z = std::max(lever_z, std::abs(truth.at(t.name)) / t.sd);

    const SystematicResult off = CalibrateRun(run);
    const double z_off = MaxZ(off, run.truth, 1e9, what);
    std::printf("%s: largest z %.2f, lever arms up to %.1f sigma; without lever-arm states chi2/dof %.2f (p %.2g), "
                "largest z %.1f\n",
                what.c_str(), z, lever_z, off.chi2 / off.dof, off.chi2_p_value, z_off);
    shown += lever_z > 5.0;
    if (lever_z > 5.0)
      EXPECT_TRUE(off.model_rejected || z_off > bound) << what << ": without the lever-arm states " << off.BriefReport();
  }
  EXPECT_GE(shown, 2);  // nav-fog's two units
  std::printf("lever arms: worst |z| %.2f (bound %.2f)\n", worst, bound);
}
