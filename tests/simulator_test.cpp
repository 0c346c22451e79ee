#include "strapcal/simulator.hpp"

#include <gtest/gtest.h>

#include <filesystem>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_csv.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
namespace fs = std::filesystem;

namespace {

// Collects the samples of a simulation in memory.
Recording RunSim(const ImuPreset& imu, const Procedure& p, const Site& site, const SimulationOptions& o,
              Session* session, SimulationTruth* truth) {
  Recording rec;
  *session = Simulate(imu, p, site, o,
                      [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                        rec.t.push_back(t);
                        rec.gyro.push_back(g);
                        rec.accel.push_back(a);
                      },
                      truth);
  return rec;
}

// An IMU whose only error is one noise term on every channel (unit scale factor, SI outputs).
ImuPreset NoiseOnly(double white, double bi, double rw) {
  ImuPreset p;
  p.truth.name = "noise-only";
  for (TriadModel* t : {&p.truth.gyro, &p.truth.accel}) {
    t->white_noise_density.setConstant(white);
    t->bias_instability.setConstant(bi);
    t->random_walk.setConstant(rw);
  }
  p.nominal = p.truth;
  return p;
}

std::vector<double> Channel(const Recording& r, int i) {
  std::vector<double> x(r.size());
  for (std::size_t k = 0; k < r.size(); ++k) x[k] = r.gyro[k](i);
  return x;
}

Procedure OneStatic(double duration_s) {
  Procedure p{"one", {}};
  ProcedureStep s;
  s.label = "ENU";
  s.c_b_n = OrientationFromLetters("ENU");
  s.duration_s = duration_s;
  p.steps.push_back(s);
  return p;
}

}  // namespace

TEST(Simulator, MeanStaticNormsOfCube24EqualGravityAndEarthRateWithinTheNoise) {
  const Site site = Site::At(43.88, 220.0);
  const ImuPreset imu = MakeImuPreset("paper-fog", 6);
  SimulationOptions o;
  o.seed = 3;
  o.dwell_s = 120;
  o.rate_hz = 100;
  o.placement_error_deg = 1.0;  // the norms must not care
  Session s;
  SimulationTruth truth;
  const Recording rec = RunSim(imu, ProcedurePreset("cube24", site.latitude_deg), site, o, &s, &truth);
  ASSERT_EQ(s.positions.size(), 24u);
  const auto means = AveragePositions(rec, s, 1.0);
  // Predicted 1-sigma of a mean norm: white noise over the dwell plus the bias-instability floor.
  const double T = o.dwell_s - 2.0;
  const double sg = std::hypot(imu.truth.gyro.white_noise_density(0) / std::sqrt(T),
                               BiasInstabilityWindowSd(imu.truth.gyro.bias_instability(0), T));
  const double sa = std::hypot(imu.truth.accel.white_noise_density(0) / std::sqrt(T),
                               BiasInstabilityWindowSd(imu.truth.accel.bias_instability(0), T));
  double chi2_g = 0, chi2_a = 0;
  for (const auto& m : means) {
    const double eg = imu.truth.gyro.Input(m.gyro).norm() - site.earth_rate_radps;
    const double ea = imu.truth.accel.Input(m.accel).norm() - site.gravity_mps2;
    EXPECT_LT(std::abs(eg), 4.5 * sg) << m.label;
    EXPECT_LT(std::abs(ea), 4.5 * sa) << m.label;
    chi2_g += eg * eg / (sg * sg);
    chi2_a += ea * ea / (sa * sa);
  }
  // The slow part of the bias instability is shared between positions, so the
  // 24 errors are not independent: bound the mean square loosely on both sides
  // (far below would mean the noise is missing, far above a wrong model).
  EXPECT_LT(chi2_g / 24, 3.0);
  EXPECT_LT(chi2_a / 24, 3.0);
  EXPECT_GT(chi2_g / 24, 0.1);
  EXPECT_GT(chi2_a / 24, 0.1);
}

TEST(Simulator, WhiteNoiseGivesTheAngleRandomWalkAtOneSecondWithinFivePercent) {
  const double N = 0.01 * units::kDegPerSqrtHour;
  SimulationOptions o;
  o.rate_hz = 10;
  o.placement_error_deg = 0;
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    o.seed = seed;
    Session s;
    SimulationTruth t;
    const Recording rec = RunSim(NoiseOnly(N, 0, 0), OneStatic(20000), Site::At(45, 0), o, &s, &t);
    const double a1 = test::AdevDirect(Channel(rec, 0), 10, 0.1);
    EXPECT_NEAR(a1 / N, 1.0, 0.05) << "seed " << seed;
  }
}

TEST(Simulator, RateRandomWalkGivesKAtThreeSecondsWithinFivePercent) {
  const double K = 1e-4;
  SimulationOptions o;
  o.rate_hz = 10;
  o.placement_error_deg = 0;
  for (std::uint64_t seed : {4u, 5u, 6u}) {
    o.seed = seed;
    Session s;
    SimulationTruth t;
    const Recording rec = RunSim(NoiseOnly(0, 0, K), OneStatic(40000), Site::At(45, 0), o, &s, &t);
    const double a3 = test::AdevDirect(Channel(rec, 1), 30, 0.1);
    EXPECT_NEAR(a3 / K, 1.0, 0.05) << "seed " << seed;
  }
}

TEST(Simulator, BiasInstabilityGivesAFlatFloorAt0Point664BWithinFivePercent) {
  const double B = 0.01 * units::kDegPerHour;
  SimulationOptions o;
  o.rate_hz = 10;
  o.placement_error_deg = 0;
  for (std::uint64_t seed : {7u, 8u}) {
    o.seed = seed;
    Session s;
    SimulationTruth t;
    const Recording rec = RunSim(NoiseOnly(0, B, 0), OneStatic(72000), Site::At(45, 0), o, &s, &t);
    const auto x = Channel(rec, 2);
    double log_mean = 0;
    const std::vector<std::size_t> ms = {100, 300, 1000, 3000};  // tau = 10 s ... 300 s
    for (std::size_t m : ms) {
      const double a = test::AdevDirect(x, m, 0.1);
      EXPECT_NEAR(a / (0.664 * B), 1.0, 0.12) << "tau " << m * 0.1 << " s, seed " << seed;
      log_mean += std::log(a / (0.664 * B)) / ms.size();
    }
    EXPECT_NEAR(std::exp(log_mean), 1.0, 0.05) << "seed " << seed;
  }
}

TEST(Simulator, RotationAboutTheVerticalAddsTheTableRateToTheUpAxis) {
  ImuPreset imu = NoiseOnly(0, 0, 0);
  const Site site = Site::At(43.88, 220.0);
  SimulationOptions o;
  o.rate_hz = 100;
  o.placement_error_deg = 0;
  Session s;
  SimulationTruth t;
  const Recording rec = RunSim(imu, ProcedurePreset("rate", site.latitude_deg, units::DegToRad(10), 2), site, o, &s, &t);
  ASSERT_EQ(s.rotations.size(), 6u);
  const int up_axis[6] = {2, 2, 1, 1, 0, 0};  // ENU, NUE, UNW
  for (std::size_t r = 0; r < 6; ++r) {
    const auto& rot = s.rotations[r];
    const std::size_t i0 = rec.LowerIndex(rot.start_s), i1 = rec.LowerIndex(rot.end_s);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (std::size_t k = i0; k < i1; ++k) mean += rec.gyro[k];
    mean /= static_cast<double>(i1 - i0);
    const int i = up_axis[r];
    // Over whole turns the horizontal Earth rate averages out; the vertical stays.
    EXPECT_NEAR(mean(i), rot.rate_radps + site.EarthRateEnu().z(), 1e-7) << rot.label;
    for (int j = 0; j < 3; ++j)
      if (j != i) EXPECT_NEAR(mean(j), 0.0, 2e-7) << rot.label;
    // The accelerometer sees gravity on the up axis throughout.
    EXPECT_NEAR(rec.accel[(i0 + i1) / 2](i), site.gravity_mps2, 1e-9);
  }
}

TEST(Simulator, SameSeedGivesByteIdenticalFilesAndAnotherSeedDifferentNoise) {
  const std::string d1 = test::TempDir("seed1"), d2 = test::TempDir("seed2"), d3 = test::TempDir("seed3");
  const std::string common = " --procedure best6 --imu nav-fog --dwell 5 --rate 100 --quiet --out ";
  ASSERT_EQ(test::RunCli("simulate --seed 11" + common + d1).exit_code, 0);
  ASSERT_EQ(test::RunCli("simulate --seed 11" + common + d2).exit_code, 0);
  ASSERT_EQ(test::RunCli("simulate --seed 12" + common + d3).exit_code, 0);
  for (const char* f : {"/imu.csv", "/truth.json", "/session.json"})
    EXPECT_EQ(ReadFile(d1 + f), ReadFile(d2 + f)) << f;
  EXPECT_NE(ReadFile(d1 + "/imu.csv"), ReadFile(d3 + "/imu.csv"));
  EXPECT_NE(ReadFile(d1 + "/truth.json"), ReadFile(d3 + "/truth.json"));
}

TEST(Simulator, WritesTheFixedFieldNamesOtherToolsRead) {
  const std::string d = test::TempDir("fields");
  ASSERT_EQ(test::RunCli("simulate --procedure rate --turns 1 --imu paper-fog --dwell 5 --rate 50 -q --out " + d).exit_code, 0);
  const Session s = LoadSession(d);
  EXPECT_NEAR(s.site->gravity_mps2, 9.804506, 1e-6);
  EXPECT_EQ(s.positions.size(), 3u);
  EXPECT_EQ(s.rotations.size(), 6u);
  EXPECT_EQ(s.positions[0].orientation, "ENU");
  const std::string truth = ReadFile(d + "/truth.json");
  for (const char* key : {"\"scale_factor\"", "\"bias\"", "\"misalignment\"", "\"white_noise_density\"",
                          "\"bias_instability\"", "\"seed\"", "\"gravity_mps2\"", "\"earth_rate_radps\""})
    EXPECT_NE(truth.find(key), std::string::npos) << key;
  const Recording rec = ReadImuCsv(d + "/imu.csv");
  EXPECT_NEAR(rec.t[1] - rec.t[0], 0.02, 1e-12);
}

TEST(SimulateCli, RejectsAnUnknownPresetWithOneClearMessageAndWritesNothing) {
  const std::string d = test::TempDir("badpreset") + "/out";
  const auto r = test::RunCli("simulate --procedure cube25 --out " + d);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err,
            "strapcal simulate: unknown procedure \"cube25\"; expected one of classic6, best6, paper-table3, cube24, "
            "paper24, tilted12, polar6, rate, sys19, hand-sequence, ferraris, multi-pose, six-rest or a JSON file\n");
  EXPECT_FALSE(fs::exists(d));
  const auto r2 = test::RunCli("simulate --imu fog9000 --out " + d);
  EXPECT_EQ(r2.exit_code, 2);
  EXPECT_EQ(r2.err, "strapcal simulate: unknown IMU \"fog9000\"; expected one of paper-fog, nav-fog, tactical-fog, mems, consumer or a JSON file\n");
}

TEST(SimulateCli, RejectsALeftHandedOrientationInAProcedureFile) {
  const std::string d = test::TempDir("lefthanded");
  WriteFileAtomic(d + "/proc.json", R"({"steps": [{"static": "ENU"}, {"static": "NEU"}]})");
  const auto r = test::RunCli("simulate --procedure " + d + "/proc.json --out " + d + "/out");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err, "strapcal simulate: " + d +
                       "/proc.json: steps[1]: orientation \"NEU\" is left-handed (x cross y = -z); swap two letters or "
                       "flip one\n");
  EXPECT_FALSE(fs::exists(d + "/out"));
}

TEST(SimulateCli, RejectsANegativeDwell) {
  const std::string d = test::TempDir("negdwell");
  const auto r = test::RunCli("simulate --dwell -5 --out " + d + "/out");
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.err, "strapcal simulate: invalid option: dwell = -5 (s); expected a finite number > 0\n");
  EXPECT_FALSE(fs::exists(d + "/out"));
}

TEST(SimulateCli, RejectsAnUnwritableOutputDirectory) {
  const std::string d = test::TempDir("unwritable");
  WriteFileAtomic(d + "/file", "x");
  const auto r = test::RunCli("simulate --dwell 5 --out " + d + "/file/sub");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find(d + "/file is a file, not a directory"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
}

namespace {

// An ideal IMU (unit scale factor, no bias, no noise, no quantization): outputs in rad/s and m/s^2.
ImuPreset Ideal() {
  ImuPreset p;
  p.truth.name = p.nominal.name = "ideal";
  return p;
}

}  // namespace

TEST(Simulator, IncrementsAreTheExactIntegralsOfTheOutputsOverEachInterval) {
  // An increment at 50 Hz equals the sum of the 16 increments at 800 Hz that
  // tile its interval, and the integral of the rates sampled at 3200 Hz.
  const Site site = Site::At(43.88, 220.0);
  const Procedure p = ProcedurePreset("hand-sequence", site.latitude_deg);
  ImuPreset imu = MakeImuPreset("nav-fog", 3);
  for (TriadModel* t : {&imu.truth.gyro, &imu.truth.accel}) {
    t->white_noise_density.setZero();
    t->bias_instability.setZero();
    t->quantization_counts.setZero();
  }
  imu.truth.accel.second_order = Eigen::Vector3d(1e-5, -2e-5, 3e-5);  // not linear in the input
  SimulationOptions o;
  o.output = SampleOutput::kIncrements;
  o.rate_hz = 50;
  Session s;
  SimulationTruth t;
  const Recording coarse = RunSim(imu, p, site, o, &s, &t);
  o.rate_hz = 800;
  const Recording fine = RunSim(imu, p, site, o, &s, &t);
  o.output = SampleOutput::kRates;
  o.rate_hz = 3200;
  const Recording rates = RunSim(imu, p, site, o, &s, &t);
  ASSERT_EQ(fine.size(), 16 * coarse.size());
  double worst_fine = 0, worst_rates = 0, scale_g = 0, scale_a = 0;
  for (std::size_t k = 0; k < coarse.size(); ++k) {
    Eigen::Vector3d g = Eigen::Vector3d::Zero(), a = Eigen::Vector3d::Zero();
    for (std::size_t j = 16 * k; j < 16 * k + 16; ++j) {
      g += fine.gyro[j];
      a += fine.accel[j];
    }
    // Trapezoid over the 64 rate samples of the interval [t - 1/50, t].
    Eigen::Vector3d gr = Eigen::Vector3d::Zero();
    for (std::size_t j = 64 * k; j < 64 * k + 64 && j + 1 < rates.size(); ++j)
      gr += 0.5 * (rates.gyro[j] + rates.gyro[j + 1]) / 3200.0;
    worst_fine = std::max({worst_fine, (g - coarse.gyro[k]).norm(), (a - coarse.accel[k]).norm() * 1e-3});
    if (64 * k + 64 < rates.size()) worst_rates = std::max(worst_rates, (gr - coarse.gyro[k]).norm());
    scale_g = std::max(scale_g, coarse.gyro[k].norm());
    scale_a = std::max(scale_a, coarse.accel[k].norm());
  }
  EXPECT_NEAR(coarse.t[0], 0.02, 1e-12);  // the interval ending at t
  EXPECT_LT(worst_fine, 1e-9 * scale_g);
  EXPECT_LT(worst_rates, 1e-5 * scale_g);  // the trapezoid's own error at 3200 Hz
  std::printf("[ figures ] increments vs their sub-intervals: %.2g (relative %.2g); vs rates at 3200 Hz: %.2g\n",
              worst_fine, worst_fine / scale_g, worst_rates / scale_g);
}

TEST(Simulator, Sys19TurnsNinetyDegreesAboutHorizontalBodyAxesAndComesBack) {
  const Site site = Site::At(43.88, 220.0);
  const Procedure p = ProcedurePreset("sys19", site.latitude_deg);
  ASSERT_EQ(p.steps.size(), 19u);
  EXPECT_EQ(p.steps[0].label, "p01-UEN");
  EXPECT_FALSE(p.steps[0].turn);
  EXPECT_EQ(p.steps[0].duration_s, 70);
  int per_axis[3] = {0, 0, 0};
  for (std::size_t i = 1; i < p.steps.size(); ++i) {
    const ProcedureStep& st = p.steps[i];
    ASSERT_TRUE(st.turn);
    EXPECT_EQ(st.turn->frame, "body");
    EXPECT_NEAR(std::abs(st.turn->angle_rad), units::kPi / 2, 1e-12);
    EXPECT_EQ(st.turn->duration_s, 9);
    EXPECT_EQ(st.duration_s, 20);
    // A two-axis table turns about a horizontal axis: the body axis is East or North.
    const Eigen::Vector3d axis_n = p.steps[i - 1].c_b_n * st.turn->axis;
    EXPECT_NEAR(axis_n.z(), 0.0, 1e-12) << st.label;
    ++per_axis[(st.turn->axis.array().abs() > 0.5).cast<int>().matrix().dot(Eigen::Vector3i(0, 1, 2))];
    EXPECT_LT((st.c_b_n - RotateAboutBodyAxis(p.steps[i - 1].c_b_n, st.turn->axis, st.turn->angle_rad)).norm(), 1e-12);
  }
  EXPECT_EQ(per_axis[0], 6);
  EXPECT_EQ(per_axis[1], 6);
  EXPECT_EQ(per_axis[2], 6);
  EXPECT_LT((p.steps.back().c_b_n - p.steps.front().c_b_n).norm(), 1e-12);
  // Simulated: 70 s, then 18 x (9 s turn + 20 s rest); the table turns exactly (5 arcsec misses).
  SimulationOptions o;
  o.rate_hz = 20;
  Session s;
  SimulationTruth t;
  RunSim(Ideal(), p, site, o, &s, &t);
  ASSERT_EQ(s.positions.size(), 19u);
  EXPECT_NEAR(s.positions.back().end_s, 70 + 18 * 29.0, 1e-9);
  for (std::size_t i = 0; i < 19; ++i) {
    const Eigen::AngleAxisd miss(Eigen::Matrix3d(t.c_b_n_true[i] * p.steps[i].c_b_n.transpose()));
    EXPECT_LT(miss.angle(), 60 * units::kArcsec) << i;
  }
}

TEST(Simulator, HandSequenceTurnsMissByDegreesWobbleAndComeToRest) {
  const Site site = Site::At(43.88, 220.0);
  const Procedure p = ProcedurePreset("hand-sequence", site.latitude_deg);
  ASSERT_EQ(p.steps.size(), 19u);
  SimulationOptions o;
  o.rate_hz = 100;
  Session s;
  SimulationTruth t;
  const Recording rec = RunSim(Ideal(), p, site, o, &s, &t);
  double miss_max = 0;
  for (std::size_t i = 1; i < 19; ++i) {
    EXPECT_GE(p.steps[i].duration_s, 10);
    EXPECT_LE(p.steps[i].duration_s, 30);
    // Each turn is 90 deg give or take its miss; the misses add up.
    const Eigen::AngleAxisd turn(Eigen::Matrix3d(t.c_b_n_true[i - 1].transpose() * t.c_b_n_true[i]));
    EXPECT_NEAR(turn.angle(), units::kPi / 2, units::DegToRad(8)) << i;
    const Eigen::AngleAxisd miss(Eigen::Matrix3d(t.c_b_n_true[i] * p.steps[i].c_b_n.transpose()));
    miss_max = std::max(miss_max, miss.angle());
  }
  EXPECT_GT(miss_max, units::DegToRad(1));
  // At rest: Earth rate and gravity only; in a turn: rate about the other axes too (wobble), and the lift.
  for (std::size_t i = 1; i < 19; ++i) {
    const SessionPosition& r = s.positions[i];
    const std::size_t k = rec.LowerIndex(0.5 * (r.start_s + r.end_s));
    EXPECT_NEAR(rec.gyro[k].norm(), site.earth_rate_radps, 1e-12);
    EXPECT_NEAR(rec.accel[k].norm(), site.gravity_mps2, 1e-9);
    const SessionPosition& before = s.positions[i - 1];
    double off_axis = 0, force = 0;
    const int axis = (p.steps[i].turn->axis.array().abs() > 0.5).cast<int>().matrix().dot(Eigen::Vector3i(0, 1, 2));
    for (std::size_t j = rec.LowerIndex(before.end_s); j < rec.LowerIndex(r.start_s); ++j) {
      for (int a = 0; a < 3; ++a)
        if (a != axis) off_axis = std::max(off_axis, std::abs(rec.gyro[j](a)));
      force = std::max(force, std::abs(rec.accel[j].norm() - site.gravity_mps2));
    }
    EXPECT_GT(off_axis, units::DegToRad(0.5)) << i;  // deg/s of wobble
    EXPECT_GT(force, 0.01) << i;                      // m/s^2 of lifting
  }
}

TEST(ProcedureFile, ATurnStepReachesTheTurnedAttitudeAndBadTurnsAreNamed) {
  const Procedure p = ProcedureFromJsonText(
      R"({"name": "two", "steps": [{"static": "ENU", "duration_s": 30},
          {"turn": {"axis": "x", "angle_deg": 90, "duration_s": 4, "profile": "bell", "wobble_deg": 0.2}, "duration_s": 15},
          {"turn": {"axis": "U", "frame": "nav", "angle_deg": -90, "duration_s": 9}, "label": "last"}]})",
      "two.json");
  ASSERT_EQ(p.steps.size(), 3u);
  ASSERT_TRUE(p.steps[1].turn);
  EXPECT_EQ(p.steps[1].label, "EUS");  // ENU turned +90 about body x
  EXPECT_EQ(p.steps[1].turn->profile, "bell");
  EXPECT_DOUBLE_EQ(p.steps[1].duration_s, 15);
  EXPECT_EQ(p.steps[2].label, "last");
  EXPECT_LT((p.steps[2].c_b_n - RotateAboutNavAxis(p.steps[1].c_b_n, Eigen::Vector3d::UnitZ(), -units::kPi / 2)).norm(),
            1e-12);
  auto msg = [](const std::string& text) {
    try {
      ProcedureFromJsonText(text, "p.json");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(msg(R"({"steps": [{"turn": {"axis": "x", "angle_deg": 90, "duration_s": 4}}]})"),
            "p.json: steps[0]: a \"turn\" step must follow a static (or turn) step, whose attitude it turns");
  EXPECT_EQ(msg(R"({"steps": [{"static": "ENU"}, {"turn": {"axis": "x", "angle_deg": 90, "duration_s": 0}}]})"),
            "p.json: steps[1]: turn duration_s = 0 (s); expected > 0 and at most 1e6");
  EXPECT_EQ(msg(R"({"steps": [{"static": "ENU"}, {"turn": {"axis": "x", "angle_deg": 1e300, "duration_s": 3}}]})"),
            "p.json: steps[1]: turn angle = 1e+300 (deg); expected a non-zero angle of at most 3600 (ten turns)");
  EXPECT_EQ(msg(R"({"steps": [{"static": "ENU"}, {"turn": {"axis": "x", "angle_deg": "90", "duration_s": 3}}]})"),
            "p.json: steps[1]: \"angle_deg\": expected a number, found string \"90\"");
  EXPECT_EQ(msg(R"({"steps": [{"static": "ENU"}, {"turn": {"axis": "q", "angle_deg": 90, "duration_s": 3}}]})"),
            "p.json: steps[1]: body turn \"axis\" must be x, y, z or [x, y, z]");
  EXPECT_EQ(
      msg(R"({"steps": [{"static": "ENU"}, {"turn": {"axis": "x", "angle_deg": 90, "duration_s": 3, "ramp_s": 2}}]})"),
      "p.json: steps[1]: turn ramp_s = 2 (s); expected 0 < ramp_s <= duration_s / 2 = 1.5");
}

TEST(SimulateCli, WritesIncrementsWithTheirOwnColumnNames) {
  const std::string d = test::TempDir("increments");
  const auto r = test::RunCli("simulate --procedure sys19 --imu nav-fog --rate 50 --output increments -q --out " + d);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::string csv = ReadFile(d + "/imu.csv");
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "t,dtheta_x,dtheta_y,dtheta_z,dv_x,dv_y,dv_z");
  EXPECT_EQ(csv.substr(csv.find('\n') + 1, 9), "0.020000,");  // the first interval ends at 1/rate
  EXPECT_NE(ReadFile(d + "/truth.json").find("\"samples\": \"increments\""), std::string::npos);
  const auto bad = test::RunCli("simulate --output pulses --out " + d + "/x");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.err.find("--output"), std::string::npos) << bad.err;
  EXPECT_FALSE(fs::exists(d + "/x"));
}

namespace {
// One static step of `dwell_s` at the level attitude: the unit left alone.
Procedure Rest(double dwell_s) {
  Procedure p;
  p.name = "rest";
  p.steps.resize(1);
  p.steps[0].label = "level";
  p.steps[0].duration_s = dwell_s;
  return p;
}
}  // namespace

TEST(Simulator, ACarriedNoiseStateSplitInTwoEqualsOneRunSampleForSample) {
  const Site site = Site::At(43.88, 220);
  for (const char* name : {"nav-fog", "mems"}) {
    ImuPreset imu = MakeImuPreset(name, 5);
    imu.truth.accel.quantization_counts.setConstant(0.37);  // the carry of a pulse output too
    SimulationOptions o;
    o.seed = 11;
    o.rate_hz = 100;
    o.placement_error_deg = 0;
    Session s;
    SimulationTruth whole_truth;
    const Recording whole = RunSim(imu, Rest(26), site, o, &s, &whole_truth);
    ASSERT_EQ(whole.size(), 2600u);
    // The same unit in two calls, the first one stopped by its sink at sample 1000 (drawn, not
    // delivered), as the live simulator stops a run when the unit is moved.
    o.noise_state = MakeNoiseState();
    std::vector<Eigen::Vector3d> g, a;
    struct Stop {};
    try {
      Simulate(imu, Rest(25), site, o,
               [&](double, const Eigen::Vector3d& gy, const Eigen::Vector3d& ac, double) {
                 if (g.size() == 1000) throw Stop{};
                 g.push_back(gy);
                 a.push_back(ac);
               },
               nullptr);
      FAIL() << "the sink did not stop the run";
    } catch (const Stop&) {
    }
    Eigen::Vector3d drift_sum = Eigen::Vector3d::Zero();
    long drift_n = 0;
    const Recording second = [&] {
      Recording rec;
      Simulate(imu, Rest(15), site, o,
               [&](double t, const Eigen::Vector3d& gy, const Eigen::Vector3d& ac, double) {
                 rec.t.push_back(t);
                 rec.gyro.push_back(gy);
                 rec.accel.push_back(ac);
                 const NoiseSample n = LastNoiseSample(*o.noise_state);
                 EXPECT_EQ(n.static_step, 0);
                 drift_sum += n.gyro_drift;
                 ++drift_n;
               },
               nullptr);
      return rec;
    }();
    ASSERT_EQ(second.size(), 1500u);
    for (std::size_t k = 0; k < 1000; ++k) {
      ASSERT_EQ(g[k], whole.gyro[k]) << name << " sample " << k;
      ASSERT_EQ(a[k], whole.accel[k]) << name << " sample " << k;
    }
    for (std::size_t k = 0; k < second.size(); ++k) {
      ASSERT_EQ(second.gyro[k], whole.gyro[k + 1001]) << name << " sample " << k + 1001;
      ASSERT_EQ(second.accel[k], whole.accel[k + 1001]) << name << " sample " << k + 1001;
    }
    // The drift is there, and the state says what it was.
    EXPECT_GT((drift_sum / drift_n).norm(), 0) << name;
    // A state drawn at one rate is not continued at another.
    o.rate_hz = 200;
    EXPECT_THROW(Simulate(imu, Rest(1), site, o, [](double, const Eigen::Vector3d&, const Eigen::Vector3d&, double) {}, nullptr),
                 UsageError);
  }
}

TEST(Simulator, TheSessionBiasIsTheTurnOnBiasPlusTheMeanDriftTheNoiseStateReports) {
  const Site site = Site::At(43.88, 220);
  const ImuPreset imu = MakeImuPreset("mems", 9);
  SimulationOptions o;
  o.seed = 4;
  o.rate_hz = 50;
  o.noise_state = MakeNoiseState();
  Eigen::Vector3d gs = Eigen::Vector3d::Zero(), as = Eigen::Vector3d::Zero();
  long n = 0, moving = 0;
  SimulationTruth truth;
  Simulate(imu, ProcedurePreset("six-rest", 43.88), site, o,
           [&](double, const Eigen::Vector3d&, const Eigen::Vector3d&, double) {
             const NoiseSample s = LastNoiseSample(*o.noise_state);
             if (s.static_step < 0) {
               ++moving;
               return;
             }
             gs += s.gyro_drift;
             as += s.accel_drift;
             ++n;
           },
           &truth);
  ASSERT_GT(n, 0);
  EXPECT_GT(moving, 0);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(truth.gyro_session_bias(i), imu.truth.gyro.bias(i) + gs(i) / n, 1e-9 * (1 + std::abs(gs(i) / n)));
    EXPECT_NEAR(truth.accel_session_bias(i), imu.truth.accel.bias(i) + as(i) / n, 1e-9 * (1 + std::abs(as(i) / n)));
    EXPECT_NE(truth.accel_session_bias(i), imu.truth.accel.bias(i));
  }
}
