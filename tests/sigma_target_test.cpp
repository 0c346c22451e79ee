// Tests of the sigma targets (sigma_target.hpp, calibrate --max-sigma): the
// dwell model's arithmetic exactly, and on simulated Ferraris and six-rest
// recordings with short rests, against the simulator's noise.
#include "strapcal/sigma_target.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "strapcal/calibrate.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/simulator.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

TEST(SigmaTarget, ParsesATermWithItsUnitAndRefusesOthers) {
  const SigmaTarget t = ParseSigmaTarget("accel_scale_ppm=200");
  EXPECT_EQ(t.term, SigmaTerm::kAccelScale);
  EXPECT_EQ(t.value, 200);
  EXPECT_TRUE(t.given);
  EXPECT_EQ(ParseSigmaTarget("gyro_bias_degph=0.5").term, SigmaTerm::kGyroBias);
  EXPECT_THROW(ParseSigmaTarget("accel_scale=200"), UsageError);
  EXPECT_THROW(ParseSigmaTarget("accel_scale_ppm=-1"), UsageError);
  EXPECT_THROW(ParseSigmaTarget("accel_scale_ppm=2x"), UsageError);
  EXPECT_NE(ValidateSigmaTargets({t, t}), "");
  EXPECT_EQ(SigmaTargets({t}).size(), AllSigmaTerms().size());
}

// White noise only (f = 1), equal rests of T: half the sigma needs four times the dwell.
TEST(SigmaTarget, WhiteNoiseNeedsFourTimesTheDwellForHalfTheSigma) {
  SigmaShortfall s;
  s.target = {SigmaTerm::kAccelScale, 50, true};
  s.reached = {100, 1};
  std::vector<RestVariance> rests;
  for (int p = 0; p < 6; ++p) rests.push_back({10.0 * p, 10.0 * p + 2, 1.0, 1.0, ""});
  ExplainShortfall(&s, rests);
  EXPECT_NEAR(s.needed_dwell_s, 8.0, 1e-9);
  EXPECT_EQ(s.short_rests.size(), 6u);
  EXPECT_NE(s.message.find("rest 6 (50.0-52.0 s): 2.0 s"), std::string::npos) << s.message;
  EXPECT_NE(s.message.find("record each rest for at least 8.0 s"), std::string::npos) << s.message;
}

// Half the variance slow (f = 1/2): a target below sigma/sqrt(2) is out of reach of any dwell.
TEST(SigmaTarget, ATargetBelowTheSlowNoiseAsksForMoreRestsNotLongerOnes) {
  SigmaShortfall s;
  s.target = {SigmaTerm::kGyroBias, 0.7, true};
  s.reached = {1.0, 0};
  std::vector<RestVariance> rests(6, RestVariance{0, 5, 2.0, 1.0, ""});
  ExplainShortfall(&s, rests);
  EXPECT_TRUE(std::isinf(s.needed_dwell_s));
  EXPECT_NE(s.message.find("no dwell reaches it"), std::string::npos) << s.message;
  EXPECT_NE(s.message.find("record more rests"), std::string::npos) << s.message;
  s.target.value = 0.8;  // 0.64 > 0.5: reachable, with the white part cut by (0.64 - 0.5)/0.5
  ExplainShortfall(&s, rests);
  EXPECT_NEAR(s.needed_dwell_s, 5.0 / 0.28, 1e-6);
}

Recording SimulateShort(const std::string& procedure, const std::string& imu, double rest_s, std::uint64_t seed,
                        double rate_hz) {
  Procedure p = ProcedurePreset(procedure, 45);
  for (auto& st : p.steps)
    if (st.kind == ProcedureStep::Kind::kStatic) st.duration_s = rest_s;
  Recording rec;
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = rate_hz;
  Simulate(MakeImuPreset(imu, seed), p, Site::At(45, 100), o,
           [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
             rec.t.push_back(t);
             rec.gyro.push_back(g);
             rec.accel.push_back(a);
           },
           nullptr);
  return rec;
}

CalibrateOptions ByProcedure() {
  CalibrateOptions o;
  o.procedure = RecordedProcedure::kAuto;
  o.latitude_deg = 45;
  o.height_m = 100;
  return o;
}

// Ferraris, MEMS, rests of 2 s: asked for 0.85 of the accelerometer
// scale-factor sigma they give, the calibration is refused naming every face
// and a dwell; recorded with that dwell, the same unit meets the target. The
// reported sigma comes from each rest's batch-means SEM (10 batches, 9 dof,
// two faces per axis: relative 1σ 1/sqrt(2·18) ≈ 0.17) scaled by sqrt(χ²/12)
// when the faces' χ² rejects (relative 1σ 1/sqrt(2·12) ≈ 0.2): about 0.26 per
// run, 0.37 for the ratio of two runs, the bound's unit.
TEST(SigmaTarget, FerrarisWithShortRestsNamesThemAndTheDwellThatMeetsTheTarget) {
  constexpr int kSeeds = 3;
  const double k = test::SigmaBound(kSeeds);
  for (std::uint64_t seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    const CalibrationResult free = Calibrate(SimulateShort("ferraris", "mems", 2.0, seed, 100), ByProcedure());
    ASSERT_EQ(free.status, CalibrationStatus::kConverged) << free.message;
    ASSERT_TRUE(free.accel);
    const double sigma = SigmaOf(*free.accel, SigmaTerm::kAccelScale)->sigma, target = 0.85 * sigma;
    CalibrateOptions o = ByProcedure();
    o.max_sigma = {{SigmaTerm::kAccelScale, target, true}};
    const CalibrationResult refused = Calibrate(SimulateShort("ferraris", "mems", 2.0, seed, 100), o);
    ASSERT_EQ(refused.status, CalibrationStatus::kFailedCheck);
    EXPECT_EQ(refused.message.rfind("the calibration misses its sigma target: accelerometer scale factor 1-sigma ", 0),
              0u) << refused.message;
    EXPECT_NE(refused.message.find("the rests are too short for their noise"), std::string::npos) << refused.message;
    const std::string advice = "record each rest for at least ";
    const auto at = refused.message.find(advice);
    ASSERT_NE(at, std::string::npos) << refused.message;
    const double dwell = std::stod(refused.message.substr(at + advice.size()));
    EXPECT_GT(dwell, 2.0);
    EXPECT_LT(dwell, 60.0);
    const CalibrationResult longer = Calibrate(SimulateShort("ferraris", "mems", dwell, seed, 100), ByProcedure());
    ASSERT_EQ(longer.status, CalibrationStatus::kConverged) << longer.message;
    const double reached = SigmaOf(*longer.accel, SigmaTerm::kAccelScale)->sigma;
    EXPECT_LT(reached, target * (1 + k * 0.37)) << "dwell " << dwell;
  }
}

// Six rests of a FOG of 40 s, datasheet prior: asked for half the gyro
// scale-factor sigma (by the Earth rate), the calibration is refused. When the
// message says no dwell reaches it (the slow noise alone exceeds the target),
// that is checked against the simulator: rests four times as long still miss
// the target; when it names a dwell, rests that long meet it within the
// sampling error of a reported σ (0.37 as above, SigmaBound of the seeds).
TEST(SigmaTarget, SixRestFogWithShortRestsSaysWhatToRecordAndTheSimulatorAgrees) {
  constexpr int kSeeds = 2;
  const double k = test::SigmaBound(kSeeds);
  for (std::uint64_t seed = 1; seed <= kSeeds; ++seed) {
    SCOPED_TRACE(seed);
    const ImuPreset preset = MakeImuPreset("paper-fog", seed);
    const Prior prior{preset.nominal.gyro, preset.nominal.accel, "datasheet"};
    CalibrateOptions o = ByProcedure();
    o.method = Method::kNormIterative;
    const CalibrationResult free = Calibrate(SimulateShort("six-rest", "paper-fog", 40.0, seed, 20), o, prior);
    ASSERT_EQ(free.status, CalibrationStatus::kConverged) << free.message;
    ASSERT_TRUE(free.gyro);
    const double sigma = SigmaOf(*free.gyro, SigmaTerm::kGyroScale)->sigma, target = sigma / 2;
    o.max_sigma = {{SigmaTerm::kGyroScale, target, true}};
    const CalibrationResult refused = Calibrate(SimulateShort("six-rest", "paper-fog", 40.0, seed, 20), o, prior);
    ASSERT_EQ(refused.status, CalibrationStatus::kFailedCheck);
    EXPECT_EQ(refused.message.rfind("the calibration misses its sigma target: gyro scale factor 1-sigma ", 0), 0u)
        << refused.message;
    const std::string advice = "record each rest for at least ";
    const auto at = refused.message.find(advice);
    o.max_sigma.clear();
    if (at == std::string::npos) {
      EXPECT_NE(refused.message.find("no dwell reaches it"), std::string::npos) << refused.message;
      const CalibrationResult longer = Calibrate(SimulateShort("six-rest", "paper-fog", 160.0, seed, 20), o, prior);
      ASSERT_EQ(longer.status, CalibrationStatus::kConverged) << longer.message;
      EXPECT_GT(SigmaOf(*longer.gyro, SigmaTerm::kGyroScale)->sigma, target) << refused.message;
    } else {
      EXPECT_NE(refused.message.find("6 of 6 are shorter"), std::string::npos) << refused.message;
      const double dwell = std::stod(refused.message.substr(at + advice.size()));
      const CalibrationResult longer = Calibrate(SimulateShort("six-rest", "paper-fog", dwell, seed, 20), o, prior);
      ASSERT_EQ(longer.status, CalibrationStatus::kConverged) << longer.message;
      EXPECT_LT(SigmaOf(*longer.gyro, SigmaTerm::kGyroScale)->sigma, target * (1 + k * 0.37)) << "dwell " << dwell;
    }
  }
}

}  // namespace
}  // namespace strapcal
