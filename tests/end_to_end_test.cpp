// End to end against truth: simulate a session with strapcal's simulator,
// average its positions, calibrate, and compare with the simulated truth.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <filesystem>
#include <functional>

#include "strapcal/atomic_file.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rate_table.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
namespace fs = std::filesystem;

namespace {

struct Sim {
  Session session;
  SimulationTruth truth;
  Recording rec;
  ImuPreset imu;
};

Sim Simulate(const std::string& imu, const std::string& procedure, std::uint64_t seed, double placement_deg,
             double rate_hz = 20, double dwell_s = 300, const std::function<void(ImuPreset&)>& edit = {}) {
  Sim s;
  const Site site = Site::At(43.88, 220.0);
  s.imu = MakeImuPreset(imu, seed);
  if (edit) edit(s.imu);
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = rate_hz;
  o.dwell_s = dwell_s;
  o.placement_error_deg = placement_deg;
  const Procedure p = procedure == "rate" ? ProcedurePreset("rate", site.latitude_deg, units::DegToRad(10), 3)
                                          : ProcedurePreset(procedure, site.latitude_deg);
  s.session = strapcal::Simulate(s.imu, p, site, o,
                                 [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                                   s.rec.t.push_back(t);
                                   s.rec.gyro.push_back(g);
                                   s.rec.accel.push_back(a);
                                 },
                                 &s.truth);
  return s;
}

// |estimate - truth| in reported sigma, for scale factor and bias of each axis.
// The bias truth is the session's (turn-on bias plus the mean slow drift over its dwells).
void ExpectWithin(const TriadCalibration& c, TriadModel truth, const Eigen::Vector3d& session_bias, double n_sigma,
                  const std::string& what) {
  truth.bias = session_bias;
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(c.scale_factor(i) - truth.scale_factor(i)), n_sigma * c.scale_factor_sd(i))
        << what << " scale factor " << "xyz"[i] << ": " << c.scale_factor(i) << " vs " << truth.scale_factor(i)
        << " sd " << c.scale_factor_sd(i);
    EXPECT_LT(std::abs(c.bias(i) - truth.bias(i)), n_sigma * c.bias_sd(i))
        << what << " bias " << "xyz"[i] << ": " << c.bias(i) << " vs " << truth.bias(i) << " sd " << c.bias_sd(i);
  }
}

}  // namespace

// nσ from the number of checks (test_util.hpp SigmaBound): 14 triad fits per
// seed (FOG accelerometers on three designs, FOG gyros on four, two grades),
// 6 numbers each, 5 seeds.
TEST(EndToEnd, NormMethodsRecoverTruthWithinTheSigmaBoundOverFiveSeedsDesignsAndGrades) {
  const std::vector<std::uint64_t> seeds = {1, 2, 3, 4, 5};
  const double nsig = test::SigmaBound(14 * 6 * static_cast<int>(seeds.size()));
  int checked = 0;
  for (const std::string imu : {"nav-fog", "paper-fog", "mems"})
    for (const std::string design : {"best6", "cube24", "paper24", "polar6"})
      for (std::uint64_t seed : seeds) {
        const Sim s = Simulate(imu, design, seed, 1.0);
        const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
        const std::string what = imu + " " + design + " seed " + std::to_string(seed);
        NormOptions o;
        const TriadCalibration a = NormLM(Sensor::kAccel, pos, s.session.site->gravity_mps2, s.session.nominal->accel, o);
        // mems accelerometers have misalignment and K2 the m6 model does not fit; compare what m6 estimates
        // only where the truth is the m6 model's (FOG grades).
        // polar6 is a gyro design: its tilted positions make the accelerometers'
        // non-orthogonality a first-order error of m6. mems accelerometers carry
        // misalignment and K2 that m6 does not model (see the m12q test).
        if (imu != "mems" && design != "polar6")
          ExpectWithin(a, s.truth.imu.accel, s.truth.accel_session_bias, nsig, what + " accel");
        else EXPECT_TRUE(a.converged()) << what;
        if (imu == "mems") continue;  // Earth rate is far below MEMS gyro noise (docs/theory.md §6.5)
        const TriadCalibration g = NormIterative(Sensor::kGyro, pos, s.session.site->earth_rate_radps, s.session.nominal->gyro, o);
        ExpectWithin(g, s.truth.imu.gyro, s.truth.gyro_session_bias, nsig, what + " gyro");
        checked += design == "polar6" ? 1 : 2;
      }
  EXPECT_EQ(checked, 14 * static_cast<int>(seeds.size()));
}

TEST(EndToEnd, MemsAccelerometersAreRecoveredByM9OnPaper24WithinTheReportedSigma) {
  const std::vector<std::uint64_t> seeds = {1, 2, 3, 4, 5};
  const double nsig = test::SigmaBound(9 * static_cast<int>(seeds.size()));  // K, B, 3 E per seed
  for (std::uint64_t seed : seeds) {
    const Sim s = Simulate("mems", "paper24", seed, 1.0, 20, 120);
    const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
    NormOptions o;
    o.model = NormModel::kM12q;
    const TriadCalibration a = NormLM(Sensor::kAccel, pos, s.session.site->gravity_mps2, s.session.nominal->accel, o);
    const TriadModel t = TriangularEquivalent(s.truth.imu.accel);
    ASSERT_TRUE(a.misalignment.has_value());
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs(a.scale_factor(i) - t.scale_factor(i)), nsig * a.scale_factor_sd(i)) << "seed " << seed;
      EXPECT_LT(std::abs(a.bias(i) - s.truth.accel_session_bias(i)), nsig * a.bias_sd(i)) << "seed " << seed;
    }
    for (auto [i, j] : {std::pair{0, 1}, {0, 2}, {1, 2}})
      EXPECT_LT(std::abs((*a.misalignment)(i, j) - t.misalignment(i, j)), nsig * (*a.misalignment_sd)(i, j))
          << "seed " << seed << " E" << i << j;
  }
}

TEST(EndToEnd, RateTestRecoversGyroScaleFactorsWithinTheSigmaBoundOverFiveSeeds) {
  const std::vector<std::uint64_t> seeds = {1, 2, 3, 4, 5};
  const double nsig = test::SigmaBound(3 * static_cast<int>(seeds.size()));
  for (std::uint64_t seed : seeds) {
    const Sim s = Simulate("paper-fog", "rate", seed, 5.0 / 3600, 50, 60);
    const RateTestResult r = RateTestCalibrate(s.rec, RateRunsFromSession(s.session), *s.session.site);
    for (int i = 0; i < 3; ++i) {
      const double K = s.truth.imu.gyro.scale_factor(i);
      EXPECT_LT(std::abs(r.calibration.scale_factor(i) - K), nsig * r.calibration.scale_factor_sd(i))
          << "seed " << seed << " axis " << i;
      EXPECT_LT(r.calibration.scale_factor_sd(i) / std::abs(K), 2e-6);  // sub-ppm, as a rate test should be
    }
  }
}

TEST(EndToEnd, Pos24RecoversAccelBiasScaleFactorAndMisalignmentWithinTheSigmaBoundOverFiveSeeds) {
  const std::vector<std::uint64_t> seeds = {1, 2, 3, 4, 5};
  const double nsig = test::SigmaBound(12 * static_cast<int>(seeds.size()));  // K, B, 6 E per seed
  for (std::uint64_t seed : seeds) {
    const Sim s = Simulate("paper-fog", "paper24", seed, 0.0, 20, 300);
    const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
    KnownAttitudeOptions o;
    o.model = KnownAttitudeModel::kMisalignment;
    const KnownAttitudeResult k = KnownAttitudeCalibrate(pos, *s.session.site, o);
    ExpectWithin(k.calibration, s.truth.imu.accel, s.truth.accel_session_bias, nsig, "pos24 seed " + std::to_string(seed));
    ASSERT_TRUE(k.calibration.misalignment.has_value());
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (i != j)
          EXPECT_LT(std::abs((*k.calibration.misalignment)(i, j) - s.truth.imu.accel.misalignment(i, j)),
                    nsig * (*k.calibration.misalignment_sd)(i, j))
              << "seed " << seed << " E" << i << j;
  }
}

// The paper's point (docs/theory.md §6.3): a known-attitude fit takes the table's
// pointing error as accelerometer error (1 arcsec ~ 4.85 ug), a norm fit does not.
TEST(EndToEnd, TablePointingErrorDegradesKnownAttitudeBiasButNotTheNormMethod) {
  double ka2 = 0, norm2 = 0;
  int n = 0;
  for (std::uint64_t seed : {1u, 2u, 3u, 4u, 5u, 6u}) {
    const Sim s = Simulate("paper-fog", "paper24", seed, 20.0 / 3600, 10, 300);
    const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
    const KnownAttitudeResult k = KnownAttitudeCalibrate(pos, *s.session.site, {});
    const TriadCalibration m = NormLM(Sensor::kAccel, pos, s.session.site->gravity_mps2, s.session.nominal->accel, {});
    for (int i = 0; i < 3; ++i) {
      const double K = s.truth.imu.accel.scale_factor(i);
      const double ek = units::MpssToMicroG((k.calibration.bias(i) - s.truth.accel_session_bias(i)) / K);
      const double en = units::MpssToMicroG((m.bias(i) - s.truth.accel_session_bias(i)) / K);
      ka2 += ek * ek;
      norm2 += en * en;
      ++n;
    }
  }
  const double ka_rms = std::sqrt(ka2 / n), norm_rms = std::sqrt(norm2 / n);
  std::printf("20 arcsec table pointing error, paper24, 6 seeds: accel bias rms known-attitude %.2f ug, norm %.2f ug\n",
              ka_rms, norm_rms);
  // 20" x 3 axes of pointing error ~ g * 20" / 6 on this design (16 ug): the norm stays at its noise level.
  EXPECT_GT(ka_rms, 8.0);
  EXPECT_LT(norm_rms, 0.5 * ka_rms);
}

TEST(EndToEnd, TiltAidedReachesHundredsOfPpmOnTheTableThreeDesignWherePlainNormGivesPercent) {
  // The accelerometers cannot be calibrated on Table 3 (two positions put z up):
  // calibrate them first on best6, then the gyros on Table 3 with that vertical.
  const Sim b = Simulate("nav-fog", "best6", 7, 1.0, 20, 300);
  NormOptions o;
  const TriadCalibration a = NormLM(Sensor::kAccel, AveragePositions(b.rec, b.session, 2.0, 20, &*b.session.nominal),
                                    b.session.site->gravity_mps2, b.session.nominal->accel, o);
  const Sim s = Simulate("nav-fog", "paper-table3", 7, 1.0, 20, 300);
  const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
  const TriadCalibration t = TiltAidedGyro(pos, a, *s.session.site, s.session.nominal->gyro, o);
  o.accept_weak_design = true;  // the plain norm refuses this design; force it to show the number
  const TriadCalibration p = NormLM(Sensor::kGyro, pos, s.session.site->earth_rate_radps, s.session.nominal->gyro, o);
  for (int i = 0; i < 3; ++i) {
    const double K = std::abs(s.truth.imu.gyro.scale_factor(i));
    const double tilt_ppm = t.scale_factor_sd(i) / K * 1e6, plain_ppm = p.scale_factor_sd(i) / K * 1e6;
    std::printf("paper-table3 gyro %c: tilt-aided %.0f ppm, plain norm %.0f ppm\n", "xyz"[i], tilt_ppm, plain_ppm);
    EXPECT_LT(tilt_ppm, 1000.0);
    EXPECT_GT(plain_ppm, 5000.0);
    // One seed: the claim is the σ's size; its 3 truth checks get the bound for 3.
    EXPECT_LT(std::abs(t.scale_factor(i) - s.truth.imu.gyro.scale_factor(i)), test::SigmaBound(3) * t.scale_factor_sd(i));
  }
}

TEST(EndToEnd, NonOrthogonalityFittedWithM6IsFlaggedByChiSquareAndM9FitsIt) {
  const Sim s = Simulate("tactical-fog", "paper24", 4, 1.0, 20, 300);  // 60" misalignments
  const auto pos = AveragePositions(s.rec, s.session, 2.0, 20, &*s.session.nominal);
  NormOptions o;
  const TriadCalibration m6 = NormLM(Sensor::kAccel, pos, s.session.site->gravity_mps2, s.session.nominal->accel, o);
  o.model = NormModel::kM9;
  const TriadCalibration m9 = NormLM(Sensor::kAccel, pos, s.session.site->gravity_mps2, s.session.nominal->accel, o);
  EXPECT_TRUE(m6.model_rejected) << "chi2 " << m6.chi2 << " dof " << m6.dof;
  EXPECT_FALSE(m9.model_rejected) << "chi2 " << m9.chi2 << " dof " << m9.dof;
}

// --model auto (the default on a recording without a session): the richest
// norm model the detected rests identify, the others named with what to record.
namespace {
struct AutoRun {
  Sim sim;
  CalibrationResult r;
};
AutoRun CalibrateRecordingWithModelAuto(const std::string& procedure, std::uint64_t seed,
                                        const std::function<void(ImuPreset&)>& edit = {}) {
  AutoRun a{Simulate("mems", procedure, seed, 1.0, 20, 60, edit), {}};
  CalibrateOptions o;
  o.method = Method::kNormLM;
  o.gravity_mps2 = a.sim.session.site->gravity_mps2;
  Prior prior;  // the datasheet values: their flicker floor goes into every rest's sigma
  prior.accel = a.sim.session.nominal->accel;
  prior.gyro = a.sim.session.nominal->gyro;
  a.r = Calibrate(a.sim.rec, o, prior);
  return a;
}
std::string LeftOut(const CalibrationResult& r) {
  std::string s;
  for (const auto& w : r.warnings)
    if (w.rfind("--model auto left out", 0) == 0) s += w + "\n";
  return s;
}
// Scale factor, bias (the session's), and what else the model fitted, against truth in the norm's convention.
void ExpectAccelWithin(const TriadCalibration& a, const Sim& s, double k, const std::string& what) {
  const TriadModel t = TriangularEquivalent(s.truth.imu.accel);
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(a.scale_factor(i) - t.scale_factor(i)), k * a.scale_factor_sd(i)) << what << " K" << i;
    EXPECT_LT(std::abs(a.bias(i) - s.truth.accel_session_bias(i)), k * a.bias_sd(i)) << what << " B" << i;
  }
  if (a.misalignment)
    for (auto [i, j] : {std::pair{0, 1}, {0, 2}, {1, 2}})
      EXPECT_LT(std::abs((*a.misalignment)(i, j) - t.misalignment(i, j)), k * (*a.misalignment_sd)(i, j)) << what << " E" << i << j;
  if (a.second_order)
    for (int i = 0; i < 3; ++i)
      EXPECT_LT(std::abs((*a.second_order)(i) - t.second_order(i)), k * (*a.second_order_sd)(i)) << what << " K2" << i;
}
}  // namespace

TEST(ModelAuto, AxisAlignedFacesFallBackToM6AndSayMisalignmentNeedsFaceIdentitiesOrTiltedRests) {
  const double k = test::SigmaBound(5 * 6);
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    // m6 is the truth's family here: no quadratic term (a misalignment of mrad moves the norm of a face by ~1e-6).
    const AutoRun a = CalibrateRecordingWithModelAuto("cube24", seed, [](ImuPreset& p) { p.truth.accel.second_order.setZero(); });
    ASSERT_EQ(a.r.status, CalibrationStatus::kConverged) << a.r.message;
    ASSERT_TRUE(a.r.accel);
    EXPECT_EQ(a.r.accel->model, "m6") << "seed " << seed;
    const std::string l = LeftOut(a.r);
    EXPECT_NE(l.find("accelerometer misalignment: the rests do not identify model m9"), std::string::npos) << l;
    EXPECT_NE(l.find("it needs the face identities (--procedure ferraris"), std::string::npos) << l;
    EXPECT_NE(l.find("or tilted rests"), std::string::npos) << l;
    ExpectAccelWithin(*a.r.accel, a.sim, k, "seed " + std::to_string(seed));
  }
}

TEST(ModelAuto, TiltedRestsKeepM12qWhenTheyIdentifyIt) {
  const double k = test::SigmaBound(5 * 12);
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const AutoRun a = CalibrateRecordingWithModelAuto("paper24", seed);
    ASSERT_EQ(a.r.status, CalibrationStatus::kConverged) << a.r.message;
    ASSERT_TRUE(a.r.accel);
    EXPECT_EQ(a.r.accel->model, "m12q") << "seed " << seed;
    EXPECT_EQ(LeftOut(a.r), "");
    ASSERT_TRUE(a.r.accel->second_order);
    ExpectAccelWithin(*a.r.accel, a.sim, k, "seed " + std::to_string(seed));
  }
}

TEST(ModelAuto, TwelveRestsFallBackToM9AndAskForFifteen) {
  const double k = test::SigmaBound(5 * 9);
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const AutoRun a = CalibrateRecordingWithModelAuto("tilted12", seed, [](ImuPreset& p) { p.truth.accel.second_order.setZero(); });
    ASSERT_EQ(a.r.status, CalibrationStatus::kConverged) << a.r.message;
    ASSERT_TRUE(a.r.accel);
    EXPECT_EQ(a.r.accel->model, "m9") << "seed " << seed;
    const std::string l = LeftOut(a.r);
    EXPECT_NE(l.find("model m12q (12 rests for 12 parameters: fewer than 3 left to check the fit)"), std::string::npos) << l;
    EXPECT_NE(l.find("record at least 15 rests"), std::string::npos) << l;
    ExpectAccelWithin(*a.r.accel, a.sim, k, "seed " + std::to_string(seed));
  }
}
