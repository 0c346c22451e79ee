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
            "paper24, tilted12, polar6, rate or a JSON file\n");
  EXPECT_FALSE(fs::exists(d));
  const auto r2 = test::RunCli("simulate --imu fog9000 --out " + d);
  EXPECT_EQ(r2.exit_code, 2);
  EXPECT_EQ(r2.err, "strapcal simulate: unknown IMU \"fog9000\"; expected one of paper-fog, nav-fog, tactical-fog, mems or a JSON file\n");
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
  EXPECT_EQ(r.err, "strapcal simulate: invalid option: dwell = -5 (s); expected > 0\n");
  EXPECT_FALSE(fs::exists(d + "/out"));
}

TEST(SimulateCli, RejectsAnUnwritableOutputDirectory) {
  const std::string d = test::TempDir("unwritable");
  WriteFileAtomic(d + "/file", "x");
  const auto r = test::RunCli("simulate --dwell 5 --out " + d + "/file/sub");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("cannot create the output directory"), std::string::npos) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1);
}
