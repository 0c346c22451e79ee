#include "strapcal/known_attitude.hpp"
#include "strapcal/procedure.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/units.hpp"
#include "trad_test_support.hpp"

using namespace strapcal;
using strapcal::trad_test::Normal;
using strapcal::trad_test::PaperImu;
using strapcal::trad_test::PaperSite;

namespace {

constexpr double kDwell = 300.0;  // s per position

// The designs are the procedure presets: the paper's 24 positions (docs/theory.md
// §8.2: UNW, WUN, NWU each turned about North in 45 deg steps) and the classic six.
std::vector<Eigen::Matrix3d> Paper24() { return StaticAttitudes(ProcedurePreset("paper24", 43.88)); }
std::vector<Eigen::Matrix3d> Classic6() { return StaticAttitudes(ProcedurePreset("classic6", 43.88)); }

// Cube corners: gravity along (±1, ±1, ±1)/√3 in body, so every |u_i| = g/√3.
std::vector<Eigen::Matrix3d> CubeCorners() {
  std::vector<Eigen::Matrix3d> out;
  for (int s = 0; s < 8; ++s) {
    const Eigen::Vector3d v(s & 1 ? -1 : 1, s & 2 ? -1 : 1, s & 4 ? -1 : 1);
    // C_b^n maps body v to Up.
    out.push_back(Eigen::Quaterniond::FromTwoVectors(v.normalized(), Eigen::Vector3d::UnitZ()).toRotationMatrix());
  }
  return out;
}

// Position means ȳ_p = truth.Output(C_n^b r, f) + K∘noise/√n, with the true
// attitude perturbed by `pointing_rad` (1σ per angle) and the commanded kept.
std::vector<PositionMean> Synthesize(const std::vector<Eigen::Matrix3d>& cmd, const TriadModel& truth, Sensor s,
                                     const Site& site, Normal& rnd, double pointing_rad = 0.0) {
  std::vector<PositionMean> out;
  int p = 0;
  for (const auto& c : cmd) {
    const Eigen::Matrix3d c_true = pointing_rad > 0 ? Eigen::Matrix3d(SmallRotation(pointing_rad * rnd.Vec()) * c) : c;
    const Eigen::Vector3d f = c_true.transpose() * site.SpecificForceEnu();
    const Eigen::Vector3d w = c_true.transpose() * site.EarthRateEnu();
    const Eigen::Vector3d sem_u = truth.white_noise_density / std::sqrt(kDwell);
    const Eigen::Vector3d sem = truth.scale_factor.cwiseAbs().cwiseProduct(sem_u);
    PositionMean m;
    m.label = "p" + std::to_string(++p);
    m.n_samples = 30000;
    m.c_b_n = c;
    const Eigen::Vector3d y = truth.Output(s == Sensor::kAccel ? f : w, f) + sem.cwiseProduct(rnd.Vec());
    if (s == Sensor::kAccel) {
      m.accel = y;
      m.accel_sem = sem;
    } else {
      m.gyro = y;
      m.gyro_sem = sem;
    }
    out.push_back(m);
  }
  return out;
}

double MaxNormalizedError(const TriadCalibration& c, const TriadModel& t, bool misalignment) {
  double z = 0.0;
  for (int i = 0; i < 3; ++i) {
    z = std::max(z, std::fabs(c.bias(i) - t.bias(i)) / c.bias_sd(i));
    z = std::max(z, std::fabs(c.scale_factor(i) - t.scale_factor(i)) / c.scale_factor_sd(i));
    if (misalignment)
      for (int j = 0; j < 3; ++j)
        if (i != j)
          z = std::max(z, std::fabs((*c.misalignment)(i, j) - t.misalignment(i, j)) / (*c.misalignment_sd)(i, j));
  }
  return z;
}

}  // namespace

TEST(KnownAttitude, Paper24PositionDesignRecoversAccelBiasScaleAndMisalignmentWithinTheSigmaBound) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().accel;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    Normal rnd(seed);
    const auto pos = Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd);
    const KnownAttitudeResult r = KnownAttitudeCalibrate(pos, site, {});
    const TriadCalibration& c = r.calibration;
    EXPECT_EQ(c.model, "m12");
    EXPECT_EQ(c.dof, 3 * 24 - 12);
    EXPECT_LT(MaxNormalizedError(c, truth, true), strapcal::test::SigmaBound(10 * 12)) << "seed " << seed;
    if (seed == 1) {
      const double g = site.gravity_mps2;
      std::printf("[ figures ] paper24 accel: sd(bias) %.3f ug, sd(K)/K %.3f ppm, sd(E) %.4f arcsec; "
                  "errors: bias %.3f ug, K %.3f ppm, E %.4f arcsec (axis x); %s\n",
                  c.bias_sd(0) / std::fabs(c.scale_factor(0)) / units::kMicroG,
                  c.scale_factor_sd(0) / std::fabs(c.scale_factor(0)) / units::kPpm,
                  (*c.misalignment_sd)(0, 1) / units::kArcsec,
                  (c.bias(0) - truth.bias(0)) / std::fabs(truth.scale_factor(0)) / units::kMicroG,
                  (c.scale_factor(0) / truth.scale_factor(0) - 1) / units::kPpm,
                  ((*c.misalignment)(0, 1) - truth.misalignment(0, 1)) / units::kArcsec, r.BriefReport().c_str());
      // Known-attitude CRLB on paper24 (docs/theory.md §6.3): sd(b) = 0.204 σ_u, sd(K)/K = 0.354 σ_u/g with
      // σ_u = 10 ug/√Hz / √300 s = 0.577 ug; reported 1σ may be inflated by χ²/dof ≥ 1.
      const double sigma_u = 10.0 / std::sqrt(kDwell);  // ug
      const double sd_b = c.bias_sd(0) / std::fabs(c.scale_factor(0)) / units::kMicroG;
      const double sd_k = c.scale_factor_sd(0) / std::fabs(c.scale_factor(0));
      EXPECT_GT(sd_b, 0.99 * 0.204 * sigma_u);
      EXPECT_LT(sd_b, 1.5 * 0.204 * sigma_u);
      EXPECT_GT(sd_k, 0.99 * 0.354 * sigma_u * units::kMicroG / g);
      EXPECT_LT(sd_k, 1.5 * 0.354 * sigma_u * units::kMicroG / g);
    }
  }
}

TEST(KnownAttitude, ReportedSigmaMatchesTheMonteCarloScatterOnThePaper24Design) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().accel;
  const int trials = 300;
  Eigen::Vector3d ms_b = Eigen::Vector3d::Zero(), ms_k = Eigen::Vector3d::Zero(), v_b = Eigen::Vector3d::Zero(),
                  v_k = Eigen::Vector3d::Zero();
  double ms_e = 0.0, v_e = 0.0;
  for (int t = 0; t < trials; ++t) {
    Normal rnd(9000 + t);
    const auto c = KnownAttitudeCalibrate(Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd), site, {}).calibration;
    ms_b += (c.bias - truth.bias).cwiseAbs2() / trials;
    ms_k += (c.scale_factor - truth.scale_factor).cwiseAbs2() / trials;
    v_b += c.bias_sd.cwiseAbs2() / trials;
    v_k += c.scale_factor_sd.cwiseAbs2() / trials;
    ms_e += std::pow((*c.misalignment)(1, 2) - truth.misalignment(1, 2), 2) / trials;
    v_e += std::pow((*c.misalignment_sd)(1, 2), 2) / trials;
  }
  const Eigen::Vector3d rb = ms_b.cwiseSqrt().cwiseQuotient(v_b.cwiseSqrt());
  const Eigen::Vector3d rk = ms_k.cwiseSqrt().cwiseQuotient(v_k.cwiseSqrt());
  const double re = std::sqrt(ms_e / v_e);
  std::printf("[ figures ] paper24 accel, %d trials: rms error / rms reported sigma: bias %.2f %.2f %.2f, K %.2f %.2f "
              "%.2f, E_yz %.2f\n", trials, rb(0), rb(1), rb(2), rk(0), rk(1), rk(2), re);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(rb(i), 0.8);
    EXPECT_LT(rb(i), 1.1);
    EXPECT_GT(rk(i), 0.8);
    EXPECT_LT(rk(i), 1.1);
  }
  EXPECT_GT(re, 0.8);
  EXPECT_LT(re, 1.1);
}

TEST(KnownAttitude, ClassicSixPositionEqualsTheClosedFormMeanAndHalfDifference) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().accel;
  Normal rnd(7);
  const auto pos = Synthesize(Classic6(), truth, Sensor::kAccel, site, rnd);
  const KnownAttitudeResult r = KnownAttitudeCalibrate(pos, site, {});
  // b = mean of the six; column i of M = (y_{+i} - y_{-i}) / (2g)  (docs/theory.md §8.1).
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const auto& p : pos) b += p.accel / 6.0;
  const double g = site.gravity_mps2;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.calibration.bias(i), b(i), 1e-9 * std::fabs(b(i)) + 1e-9);
    const Eigen::Vector3d col = (pos[2 * i].accel - pos[2 * i + 1].accel) / (2 * g);
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(r.coefficients(j, i), col(j), 1e-9 * truth.scale_factor.cwiseAbs().maxCoeff());
  }
  EXPECT_EQ(r.calibration.dof, 18 - 12);
}

TEST(KnownAttitude, TwentyArcsecTablePointingErrorDegradesAccelBiasByAboutGTimesDeltaTheta) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().accel;
  const double sec = 20.0;
  KnownAttitudeOptions o;
  o.table_pointing_error_arcsec = sec;
  // g·δθ for 20 arcsec: 4.85 ug per arcsec.
  const double g_dtheta_ug = site.gravity_mps2 * sec * units::kArcsec / units::kMicroG;
  EXPECT_NEAR(g_dtheta_ug, 20 * 4.85, 1.0);
  Eigen::Vector3d ms_clean = Eigen::Vector3d::Zero(), ms_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d predicted = Eigen::Vector3d::Zero(), reported = Eigen::Vector3d::Zero();
  const int trials = 200;
  int rejected = 0;
  for (int t = 0; t < trials; ++t) {
    Normal rnd(1000 + t);
    const auto clean = Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd);
    const auto pointed = Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd, sec * units::kArcsec);
    const auto rc = KnownAttitudeCalibrate(clean, site, o);
    const auto rp = KnownAttitudeCalibrate(pointed, site, o);
    const Eigen::Vector3d k = truth.scale_factor.cwiseAbs() * units::kMicroG;  // counts per ug
    ms_clean += (rc.calibration.bias - truth.bias).cwiseQuotient(k).cwiseAbs2() / trials;
    ms_point += (rp.calibration.bias - truth.bias).cwiseQuotient(k).cwiseAbs2() / trials;
    predicted = rp.pointing_bias_sd.cwiseQuotient(k);
    reported += rp.calibration.bias_sd.cwiseQuotient(k) / trials;
    rejected += rp.calibration.model_rejected ? 1 : 0;
  }
  const Eigen::Vector3d rms_clean = ms_clean.cwiseSqrt(), rms_point = ms_point.cwiseSqrt();
  std::printf("[ figures ] paper24 accel bias rms error over %d trials: no pointing error %.3f %.3f %.3f ug; "
              "20 arcsec pointing error %.2f %.2f %.2f ug (predicted %.2f %.2f %.2f ug, mean reported 1-sigma "
              "%.2f %.2f %.2f ug); g*dtheta = %.2f ug\n",
              trials, rms_clean(0), rms_clean(1), rms_clean(2), rms_point(0), rms_point(1), rms_point(2),
              predicted(0), predicted(1), predicted(2), reported(0), reported(1), reported(2), g_dtheta_ug);
  for (int i = 0; i < 3; ++i) {
    // Noise only: the CRLB's 0.204 σ_u = 0.118 ug (±5 % from 200 trials).
    EXPECT_NEAR(rms_clean(i), 0.204 * 10.0 / std::sqrt(kDwell), 0.15 * 0.118);
    // Degraded about 140×, to g·δθ·√(Σ_p (1 − u_pi²/g²))/P = g·δθ/6 = 16.2 ug on this design.
    EXPECT_NEAR(predicted(i), g_dtheta_ug / 6.0, 0.01 * g_dtheta_ug / 6.0);
    EXPECT_GT(rms_point(i), 12.0);
    EXPECT_LT(rms_point(i), 21.0);
    EXPECT_GT(rms_point(i) / predicted(i), 0.8);        // prediction holds
    EXPECT_LT(rms_point(i) / predicted(i), 1.25);
    EXPECT_GT(reported(i) / predicted(i), 0.8);         // reported 1σ follows from the residual scatter
    EXPECT_LT(reported(i) / predicted(i), 1.25);
  }
  EXPECT_EQ(rejected, trials);  // the χ² check sees the pointing error
}

TEST(KnownAttitude, GyroOn24PositionsRecoversBiasFromEarthRateAndReportsAWeakScaleFactor) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().gyro;
  KnownAttitudeOptions o;
  o.sensor = Sensor::kGyro;
  o.model = KnownAttitudeModel::kBiasScale;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    Normal rnd(seed);
    const auto pos = Synthesize(Paper24(), truth, Sensor::kGyro, site, rnd);
    const auto r = KnownAttitudeCalibrate(pos, site, o);
    const auto& c = r.calibration;
    EXPECT_EQ(c.model, "m6");
    EXPECT_FALSE(c.misalignment.has_value());
    for (int i = 0; i < 3; ++i) {
      const double nsig = strapcal::test::SigmaBound(10 * 6);
      EXPECT_LT(std::fabs(c.bias(i) - truth.bias(i)), nsig * c.bias_sd(i)) << "seed " << seed;
      // Unmodelled misalignment (tens of arcsec × 15 deg/h) is far below the noise here.
      EXPECT_LT(std::fabs(c.scale_factor(i) - truth.scale_factor(i)), nsig * c.scale_factor_sd(i)) << "seed " << seed;
      EXPECT_GT(c.scale_factor_sd(i) / std::fabs(c.scale_factor(i)), 1e-4);  // >= 100 ppm: weak
    }
    if (seed == 1)
      std::printf("[ figures ] paper24 gyro (static Earth rate): sd(bias) %.4f deg/h, sd(K)/K %.0f ppm\n",
                  units::RadpsToDegph(c.bias_sd(0) / std::fabs(c.scale_factor(0))),
                  c.scale_factor_sd(0) / std::fabs(c.scale_factor(0)) / units::kPpm);
  }
}

TEST(KnownAttitude, RecoversSecondOrderCoefficientsOnThePaper24PositionDesign) {
  const Site site = PaperSite();
  TriadModel truth = PaperImu().accel;
  truth.second_order = Eigen::Vector3d(1.0e-6, -2.0e-6, 1.5e-6);  // 1/(m/s^2): ~10-20 ug/g^2
  KnownAttitudeOptions o;
  o.model = KnownAttitudeModel::kSecondOrder;
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    Normal rnd(seed);
    const auto r = KnownAttitudeCalibrate(Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd), site, o);
    const auto& c = r.calibration;
    EXPECT_EQ(c.model, "m15");
    EXPECT_TRUE(r.second_order_dropped.empty());
    ASSERT_TRUE(c.second_order.has_value());
    const double nsig = strapcal::test::SigmaBound(10 * 15);  // 10 seeds, 15 parameters
    EXPECT_LT(MaxNormalizedError(c, truth, true), nsig) << "seed " << seed;
    for (int i = 0; i < 3; ++i)
      EXPECT_LT(std::fabs((*c.second_order)(i) - truth.second_order(i)), nsig * (*c.second_order_sd)(i));
  }
}

// A second-order term of a lower-grade accelerometer (about 100-200 ug/g^2),
// many sigma above zero: the estimate must find it, not only stay within its
// sigma of it. With K2 at a few sigma (the test above) a wrong regressor for
// it (u|u| for u^2, which on the ±1 faces equals the scale-factor column)
// still passes; here it cannot.
TEST(KnownAttitude, RecoversALargeSecondOrderTermWellAboveItsSigmaOnThePaper24PositionDesign) {
  const Site site = PaperSite();
  TriadModel truth = PaperImu().accel;
  truth.second_order = Eigen::Vector3d(1.0e-5, -2.0e-5, 1.5e-5);  // 1/(m/s^2)
  KnownAttitudeOptions o;
  o.model = KnownAttitudeModel::kSecondOrder;
  const double nsig = strapcal::test::SigmaBound(5 * 3);  // 5 seeds, 3 terms
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    Normal rnd(seed);
    const auto r = KnownAttitudeCalibrate(Synthesize(Paper24(), truth, Sensor::kAccel, site, rnd), site, o);
    const auto& c = r.calibration;
    ASSERT_TRUE(c.second_order.has_value() && c.second_order_sd.has_value());
    for (int i = 0; i < 3; ++i) {
      EXPECT_GT(std::fabs(truth.second_order(i)), 10 * (*c.second_order_sd)(i)) << "the test needs K2 well above sigma";
      EXPECT_LT(std::fabs((*c.second_order)(i) - truth.second_order(i)), nsig * (*c.second_order_sd)(i))
          << "seed " << seed << " K2[" << i << "]";
    }
  }
}

TEST(KnownAttitude, DropsTheSecondOrderTermWithAWarningWhenEveryAxisSeesOnlyTwoInputValues) {
  const Site site = PaperSite();
  const TriadModel truth = PaperImu().accel;
  Normal rnd(3);
  KnownAttitudeOptions o;
  o.model = KnownAttitudeModel::kSecondOrder;
  const auto r = KnownAttitudeCalibrate(Synthesize(CubeCorners(), truth, Sensor::kAccel, site, rnd), site, o);
  EXPECT_EQ(r.second_order_dropped, (std::vector<int>{0, 1, 2}));
  ASSERT_FALSE(r.calibration.warnings.empty());
  EXPECT_EQ(r.calibration.warnings[0],
            "second-order term K2_x dropped: this design cannot separate u_x^2 from bias, scale factor and "
            "misalignment (e.g. |u_x| takes only two values)");
  EXPECT_LT(MaxNormalizedError(r.calibration, truth, true), strapcal::test::SigmaBound(12));
}

TEST(KnownAttitude, RejectsASingularDesignNamingTheUnseenParameters) {
  const Site site = PaperSite();
  std::vector<Eigen::Matrix3d> xz;  // the first 8 of the 24: gravity only in the body xz plane
  for (int k = 0; k < 8; ++k) xz.push_back(Paper24()[k]);
  Normal rnd(1);
  const auto pos = Synthesize(xz, PaperImu().accel, Sensor::kAccel, site, rnd);
  try {
    KnownAttitudeCalibrate(pos, site, {});
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(),
                 "known attitude (accel): singular design: the 8 positions do not determine misalignment_xy, "
                 "scale_factor_y, misalignment_zy (their inputs span 2 independent direction(s)); add positions "
                 "that excite the unseen axes, or fit fewer parameters");
  }
  // Four positions with the same gravity direction see no scale factor at all.
  std::vector<Eigen::Matrix3d> flat;
  for (int k = 0; k < 4; ++k)
    flat.push_back(RotateAboutNavAxis(OrientationFromLetters("ENU"), Eigen::Vector3d::UnitZ(), k * 90 * units::kDeg));
  KnownAttitudeOptions o;
  o.model = KnownAttitudeModel::kBiasScale;
  EXPECT_THROW(KnownAttitudeCalibrate(Synthesize(flat, PaperImu().accel, Sensor::kAccel, site, rnd), site, o), Error);
}

TEST(KnownAttitude, RejectsTooFewPositionsWithTheParameterCount) {
  const Site site = PaperSite();
  Normal rnd(1);
  auto pos = Synthesize(Classic6(), PaperImu().accel, Sensor::kAccel, site, rnd);
  pos.resize(3);
  try {
    KnownAttitudeCalibrate(pos, site, {});
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "known attitude (accel): 3 position(s) for 4 parameters per axis (bias, scale factor, 2 "
                           "misalignments); need at least 4 positions");
  }
}

TEST(KnownAttitude, RejectsAPositionWithoutCommandedAttitude) {
  const Site site = PaperSite();
  Normal rnd(1);
  auto pos = Synthesize(Classic6(), PaperImu().accel, Sensor::kAccel, site, rnd);
  pos[4].c_b_n.reset();
  try {
    KnownAttitudeCalibrate(pos, site, {});
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "known attitude (accel): position \"p5\" has no commanded attitude (c_b_n); "
                           "known-attitude least squares needs the table's commanded orientation of every position");
  }
}

TEST(KnownAttitude, RejectsANonFiniteMeanNamingPositionAndAxis) {
  const Site site = PaperSite();
  Normal rnd(1);
  auto pos = Synthesize(Classic6(), PaperImu().accel, Sensor::kAccel, site, rnd);
  pos[1].accel.y() = std::nan("");
  try {
    KnownAttitudeCalibrate(pos, site, {});
    FAIL() << "no exception";
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "known attitude (accel): position \"p2\": mean accel y output is not finite (nan counts)");
  }
}

TEST(KnownAttitudeOptions, DefaultsAreValidAndANegativePointingErrorIsRejected) {
  KnownAttitudeOptions o;
  EXPECT_EQ(o.Validate(), "");
  o.table_pointing_error_arcsec = -1;
  EXPECT_EQ(o.Validate(), "invalid option: table_pointing_error_arcsec = -1 (arcsec); expected >= 0");
  EXPECT_THROW(KnownAttitudeCalibrate({}, PaperSite(), o), UsageError);
}

TEST(KnownAttitudeDesigns, ThePresetsPointEveryAxisUpAndDown) {
  const auto six = Classic6();
  const auto p24 = Paper24();
  ASSERT_EQ(six.size(), 6u);
  ASSERT_EQ(p24.size(), 24u);
  // Classic six: x, y, z up then down, in that order.
  for (int k = 0; k < 6; ++k) {
    const Eigen::Vector3d up_in_body = six[k].transpose() * Eigen::Vector3d::UnitZ();
    EXPECT_NEAR(up_in_body(k / 2), k % 2 == 0 ? 1.0 : -1.0, 1e-15) << k;
  }
  // Position 3 of the 24 is ENU (docs/theory.md §8.2).
  EXPECT_TRUE(p24[2].isApprox(OrientationFromLetters("ENU"), 1e-12));
}

TEST(KnownAttitude, WarnsWhenTablePointingErrorDominatesTheBiasNoise) {
  const Site site = PaperSite();
  Normal rnd(2);
  KnownAttitudeOptions o;
  o.table_pointing_error_arcsec = 20;
  const auto r = KnownAttitudeCalibrate(Synthesize(Paper24(), PaperImu().accel, Sensor::kAccel, site, rnd), site, o);
  bool found = false;
  for (const auto& w : r.calibration.warnings) found = found || w.rfind("table pointing error 20 arcsec: bias x", 0) == 0;
  EXPECT_TRUE(found);
  EXPECT_NEAR(r.input_error_per_arcsec / units::kMicroG, 4.85, 0.01);
}

TEST(KnownAttitudeModel, ToStringAndParseRoundTrip) {
  for (auto m : {KnownAttitudeModel::kBiasScale, KnownAttitudeModel::kMisalignment, KnownAttitudeModel::kSecondOrder})
    EXPECT_EQ(ParseKnownAttitudeModel(ToString(m)), m);
  EXPECT_THROW(ParseKnownAttitudeModel("m9"), UsageError);
}
