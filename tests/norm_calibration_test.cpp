// Tests of the norm calibration (docs/theory.md §3–§7) against known
// truth: position means are synthesized here from a TriadModel, never from
// the estimator itself.
#include "strapcal/norm_calibration.hpp"

#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <functional>
#include <iostream>
#include <random>

#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

bool Contains(const std::string& s, const std::string& sub) { return s.find(sub) != std::string::npos; }

constexpr double kLat = 43.88;
constexpr double kHeight = 220.0;

using Gauss = test::Normal;  // the tests' one Gaussian generator

// ---- Designs -----------------------------------------------------------------
std::vector<Matrix3d> FromLetters(const std::vector<std::string>& l) {
  std::vector<Matrix3d> out;
  for (const auto& s : l) out.push_back(OrientationFromLetters(s));
  return out;
}
const std::vector<std::string> kClassic6 = {"UNW", "DNE", "NUE", "EDN", "ENU", "NED"};
std::vector<Matrix3d> Best6() { return FromLetters({"ENU", "ESD", "NUE", "SDE", "UEN", "DES"}); }
std::vector<Matrix3d> Classic6() { return FromLetters(kClassic6); }
std::vector<Matrix3d> Table3Plus() { return FromLetters({"ENU", "UNW", "NWU", "NUE", "SDE", "DES"}); }
std::vector<Matrix3d> Cube24() {
  std::vector<Matrix3d> out;
  const std::string L = "EWNSUD";
  for (char a : L)
    for (char b : L)
      for (char c : L) {
        const Vector3d x = EnuAxis(a), y = EnuAxis(b), z = EnuAxis(c);
        if (std::abs(x.dot(y)) > 0.5 || std::abs(x.cross(y).dot(z) - 1) > 1e-9) continue;
        out.push_back(OrientationFromLetters(std::string{a, b, c}));
      }
  return out;
}
std::vector<Matrix3d> Paper24() {
  std::vector<Matrix3d> out;
  for (const char* s : {"UNW", "WUN", "NWU"})
    for (int k = 0; k < 8; ++k)
      out.push_back(RotateAboutNavAxis(OrientationFromLetters(s), Vector3d::UnitY(), k * 45 * units::kDeg));
  return out;
}
std::vector<Matrix3d> Polar6() {
  std::vector<Matrix3d> out;
  for (const auto& c : Classic6())
    out.push_back(RotateAboutNavAxis(c, Vector3d::UnitX(), -(90 - kLat) * units::kDeg));
  return out;
}

// ---- Truths ------------------------------------------------------------------
TriadModel PaperFog() {
  TriadModel m;
  m.scale_factor = Vector3d(-652.03979492, -651.92169189, 640.88696289) / units::kDegPerHour;  // counts per rad/s
  m.bias = Vector3d(87.96006012, 8.97042561, 43.89432907);
  return m;
}
TriadModel NavAccel() {
  TriadModel m;
  m.scale_factor = Vector3d(-1869.28808, -1922.35266, -1984.80529);
  m.bias = Vector3d(-81.61205292, 9.62585163, -42.87931824);
  return m;
}
TriadModel MemsAccel() {
  TriadModel m;
  m.scale_factor = Vector3d(4180.0, -4095.5, 4102.3);  // counts per m/s^2
  m.bias = Vector3d(310.0, -125.0, 42.0);
  return m;
}
// sigma_eff of a mean over T = 300 s: white N/sqrt(T) plus the flicker floor 0.664 B.
double SigmaEff(double white_per_sqrt_s, double bias_instability) {
  return std::hypot(white_per_sqrt_s / std::sqrt(300.0), 0.664 * bias_instability);
}
const double kFogSigma = SigmaEff(0.002 * units::kDegPerSqrtHour, 0.01 * units::kDegPerHour);  // ~0.0096 deg/h
const double kQuartzSigma = SigmaEff(10 * units::kMicroG, 5 * units::kMicroG);                 // ~3.4 ug
const double kMemsAccelSigma = SigmaEff(150 * units::kMicroG, 300 * units::kMicroG);           // ~199 ug

Site TestSite() { return Site::At(kLat, kHeight); }

// A prior off the truth by ~1e-3 in scale and bias (bias relative to R).
TriadModel PriorOf(const TriadModel& truth, double R) {
  TriadModel p = truth;
  p.scale_factor = truth.scale_factor.cwiseProduct(Vector3d(1 + 1.1e-3, 1 - 0.8e-3, 1 + 0.5e-3));
  p.bias = truth.bias + truth.scale_factor.cwiseProduct(Vector3d(0.6e-3, -1.0e-3, 0.7e-3)) * R;
  p.misalignment.setZero();
  p.second_order.setZero();
  return p;
}

struct Triad {
  TriadModel truth;
  double sigma = 0;  // sigma_eff per axis (input units)
};

// y_p = K∘((I+E)C_n^b r + K2∘u²) + B + K∘(sigma n); attitudes perturbed by
// 0.5–1 deg in a random direction (norm methods do not need attitude).
std::vector<PositionMean> Synthesize(const std::vector<Matrix3d>& design, const Triad& gyro, const Triad& accel,
                                     Gauss& rnd, double perturb = 1.0, std::vector<Matrix3d>* actual = nullptr) {
  const Site site = TestSite();
  std::vector<PositionMean> out;
  int k = 0;
  for (const Matrix3d& c0 : design) {
    Matrix3d c = c0;
    if (perturb > 0) {
      const Vector3d dir = rnd.Vec().normalized();
      const double ang = (0.5 + 0.5 * rnd.Uniform()) * units::kDeg * perturb;
      c = SmallRotation(dir * ang) * c0;
    }
    if (actual) actual->push_back(c);
    PositionMean pm;
    pm.label = LettersFromOrientation(c0, 1e-6).value_or("p" + std::to_string(k));
    ++k;
    const Vector3d w = c.transpose() * site.EarthRateEnu();
    const Vector3d f = c.transpose() * site.SpecificForceEnu();
    pm.gyro = gyro.truth.Output(w, f) + gyro.truth.scale_factor.cwiseProduct(gyro.sigma * rnd.Vec());
    pm.accel = accel.truth.Output(f, f) + accel.truth.scale_factor.cwiseProduct(accel.sigma * rnd.Vec());
    pm.gyro_sem = gyro.truth.scale_factor.cwiseAbs() * gyro.sigma;
    pm.accel_sem = accel.truth.scale_factor.cwiseAbs() * accel.sigma;
    pm.c_b_n = c0;
    pm.n_samples = 3000;
    out.push_back(pm);
  }
  return out;
}

double G() { return TestSite().gravity_mps2; }
double Omega() { return TestSite().earth_rate_radps; }

// Closed-form CRLB of (kappa, beta) for the norm-only m6 problem (docs/theory.md §6.2, eq. 26):
// F = sigma^-2 sum h h^T, h = [R d², R d]; returns sd(K_i)/|K_i| and sd(B_i) in counts.
std::pair<Vector3d, Vector3d> Crlb(const std::vector<Matrix3d>& attitudes, const Vector3d& ref_n, double sigma,
                                   const Vector3d& K) {
  Eigen::Matrix<double, 6, 6> F = Eigen::Matrix<double, 6, 6>::Zero();
  const double R = ref_n.norm();
  for (const Matrix3d& c : attitudes) {
    const Vector3d d = (c.transpose() * ref_n) / R;
    Eigen::Matrix<double, 6, 1> h;
    h << R * d.cwiseAbs2(), d;
    F += h * h.transpose() / (sigma * sigma);
  }
  const Eigen::Matrix<double, 6, 6> C = F.inverse();
  Vector3d sk, sb;
  for (int i = 0; i < 3; ++i) {
    sk(i) = std::sqrt(C(i, i));
    sb(i) = std::sqrt(C(3 + i, 3 + i)) * std::abs(K(i));
  }
  return {sk, sb};
}

void ExpectWithinSigma(const TriadCalibration& c, const TriadModel& truth, double nsig, const std::string& what) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_LT(std::abs(c.scale_factor(i) - truth.scale_factor(i)), nsig * c.scale_factor_sd(i))
        << what << " scale factor axis " << i << ": " << c.scale_factor(i) << " vs " << truth.scale_factor(i)
        << " sd " << c.scale_factor_sd(i);
    EXPECT_LT(std::abs(c.bias(i) - truth.bias(i)), nsig * c.bias_sd(i))
        << what << " bias axis " << i << ": " << c.bias(i) << " vs " << truth.bias(i) << " sd " << c.bias_sd(i);
  }
}

std::string ThrownMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no exception)";
}

// What a call said: the message of a refusal (an Error thrown, or a result
// whose status is not kConverged), else "(converged)".
template <typename F>
std::string Outcome(F&& f) {
  try {
    const TriadCalibration c = f();
    return c.converged() ? "(converged)" : c.message;
  } catch (const Error& e) {
    return e.what();
  }
}

}  // namespace

// ---------------------------------------------------------------------------
TEST(NormOptions, DefaultsAreValid) { EXPECT_EQ(NormOptions{}.Validate(), ""); }

TEST(NormOptions, RejectsNonPositiveToleranceWithFieldAndValue) {
  NormOptions o;
  o.tolerance = -1;
  EXPECT_EQ(o.Validate(), "invalid option: tolerance = -1 (1); expected > 0");
  EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, {}, 9.8, NavAccel(), o); }),
            "invalid option: tolerance = -1 (1); expected > 0");
}

TEST(NormModel, NamesRoundTripAndUnknownNamesAreRejected) {
  for (NormModel m : {NormModel::kM6, NormModel::kM9, NormModel::kM12q}) EXPECT_EQ(ParseNormModel(ToString(m)), m);
  EXPECT_EQ(ThrownMessage([] { ParseNormModel("m7"); }), "unknown norm model \"m7\"; expected m6, m9 or m12q");
}

TEST(NormChi2, PValuesMatchTabulatedQuantiles) {
  EXPECT_NEAR(Chi2PValue(3.841458820694124, 1), 0.05, 1e-9);
  EXPECT_NEAR(Chi2PValue(23.209251158954356, 10), 0.01, 1e-9);
  EXPECT_NEAR(Chi2PValue(5.0, 2), std::exp(-2.5), 1e-14);
  // Even dof: Q(n, x) = exp(-x) sum_{k<n} x^k/k! (continued-fraction branch).
  double term = 1, sum = 0;
  for (int k = 0; k < 25; ++k) {
    sum += term;
    term *= 50.0 / (k + 1);
  }
  EXPECT_NEAR(Chi2PValue(100.0, 50) / (std::exp(-50.0) * sum), 1.0, 1e-12);
  EXPECT_NEAR(Chi2PValue(100.0, 50), 3.454931382984864e-05, 1e-15);
  EXPECT_DOUBLE_EQ(Chi2PValue(1.0, 0), 1.0);
}

// ---- Identifiability: dilution table of docs/theory.md §5.5 ------------------
TEST(Design, DilutionsMatchTheMethodTable) {
  Gauss rnd(1);
  const Triad gyro{PaperFog(), 0}, accel{NavAccel(), 0};
  NormOptions o;
  o.max_dilution = 1e9;
  {
    const auto pos = Synthesize(Classic6(), gyro, accel, rnd, 0);
    const DesignAnalysis a = AnalyzeDesign(Sensor::kAccel, pos, G(), NavAccel(), o);
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(a.dilution(k), 0.7071, 1e-4) << k;
    EXPECT_NEAR(a.condition_number, 1.0, 1e-9);
    const DesignAnalysis g = AnalyzeDesign(Sensor::kGyro, pos, Omega(), PaperFog(), o);
    EXPECT_NEAR(g.dilution(0), 18.4, 0.05);
    EXPECT_NEAR(g.dilution(1), 18.8, 0.05);
    EXPECT_NEAR(g.dilution(2), 1.66, 0.005);
    EXPECT_EQ(g.rank, 6);
  }
  {
    const auto pos = Synthesize(Cube24(), gyro, accel, rnd, 0);
    ASSERT_EQ(pos.size(), 24u);
    const DesignAnalysis g = AnalyzeDesign(Sensor::kGyro, pos, Omega(), PaperFog(), o);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(g.dilution(k), 0.61, 0.005) << k;
    const DesignAnalysis a = AnalyzeDesign(Sensor::kAccel, pos, G(), NavAccel(), o);
    for (int k = 0; k < 6; ++k) EXPECT_NEAR(a.dilution(k), 0.3536, 1e-3) << k;
    NormOptions o9 = o;
    o9.model = NormModel::kM9;
    EXPECT_EQ(AnalyzeDesign(Sensor::kAccel, pos, G(), NavAccel(), o9).rank, 6);  // cube24 m9: rank 6/9
  }
  {
    const auto pos = Synthesize(Polar6(), gyro, accel, rnd, 0);
    const DesignAnalysis g = AnalyzeDesign(Sensor::kGyro, pos, Omega(), PaperFog(), o);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(g.dilution(k), 0.7071, 1e-3) << k;
    EXPECT_NEAR(g.condition_number, 1.0, 1e-6);
  }
}

// Reference numbers from an independent Python computation of the normalized Fisher information (docs/theory.md §5.5;
// normalized: kappa, beta/R, rad, q R).
TEST(Design, M9AndM12qDilutionsMatchTheIdentifiabilityOracle) {
  Gauss rnd(6);
  const auto pos = Synthesize(Paper24(), Triad{PaperFog(), 0}, Triad{NavAccel(), 0}, rnd, 0);
  NormOptions o;
  o.max_dilution = 1e9;
  o.model = NormModel::kM9;
  const DesignAnalysis a9 = AnalyzeDesign(Sensor::kAccel, pos, G(), NavAccel(), o);
  EXPECT_NEAR(a9.condition_number, 8.0, 0.05);
  for (int k = 6; k < 9; ++k) EXPECT_NEAR(a9.dilution(k), 1.00, 0.005) << k;
  const DesignAnalysis g9 = AnalyzeDesign(Sensor::kGyro, pos, Omega(), PaperFog(), o);
  EXPECT_NEAR(g9.condition_number, 112, 1);
  for (int k = 6; k < 9; ++k) EXPECT_NEAR(g9.dilution(k), 1.34, 0.005) << k;
  o.model = NormModel::kM12q;
  const DesignAnalysis a12 = AnalyzeDesign(Sensor::kAccel, pos, G(), NavAccel(), o);
  EXPECT_NEAR(a12.condition_number, 40.2, 0.1);
  for (int k = 0; k < 3; ++k) {
    EXPECT_NEAR(a12.dilution(k), 0.42, 0.005);
    EXPECT_NEAR(a12.dilution(3 + k), 1.12, 0.005);
    EXPECT_NEAR(a12.dilution(9 + k), 1.41, 0.005);
  }
  const auto cube = Synthesize(Cube24(), Triad{PaperFog(), 0}, Triad{NavAccel(), 0}, rnd, 0);
  const DesignAnalysis c12 = AnalyzeDesign(Sensor::kAccel, cube, G(), NavAccel(), o);
  EXPECT_EQ(c12.rank, 6);
  EXPECT_TRUE(c12.singular);
  o.model = NormModel::kM9;
  const DesignAnalysis cg9 = AnalyzeDesign(Sensor::kGyro, cube, Omega(), PaperFog(), o);
  for (int k = 6; k < 9; ++k) EXPECT_NEAR(cg9.dilution(k), 0.71, 0.005) << k;
}

TEST(Design, TiltAidedDilutionsOfTableThreeMatchTheMethodTable) {
  Gauss rnd(2);
  const auto pos = Synthesize(Table3Plus(), Triad{PaperFog(), 0}, Triad{NavAccel(), 0}, rnd, 0);
  NormOptions o;
  o.max_dilution = 1e9;
  TriadCalibration accel;
  accel.scale_factor = NavAccel().scale_factor;
  accel.bias = NavAccel().bias;
  const DesignAnalysis t = AnalyzeTiltAidedDesign(pos, accel, TestSite(), PaperFog(), o);
  EXPECT_NEAR(t.dilution(0), 0.64, 0.006);
  EXPECT_NEAR(t.dilution(1), 0.82, 0.006);
  EXPECT_NEAR(t.dilution(2), 0.87, 0.006);
  const DesignAnalysis n = AnalyzeDesign(Sensor::kGyro, pos, Omega(), PaperFog(), o);
  EXPECT_NEAR(n.dilution(0), 35.9, 0.1);
  EXPECT_NEAR(n.dilution(1), 38.0, 0.1);
  EXPECT_NEAR(n.dilution(2), 34.5, 0.1);
}

TEST(Design, TableThreeAccelerometerDesignIsRefusedNamingTheUnseenParameters) {
  Gauss rnd(3);
  const auto pos = Synthesize(Table3Plus(), Triad{PaperFog(), 0}, Triad{NavAccel(), 0}, rnd, 0);
  EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, pos, G(), NavAccel(), NormOptions{}); }),
            "norm-lm: singular accel design (6 positions, model m6, rank 5 of 6): accel scale factor z and bias z "
            "cannot be separated. Add positions with the z axis down (e.g. NED) as well as up. Use --accept-weak-design "
            "to solve anyway.");
  // The four legible rows alone are too few.
  const std::vector<PositionMean> four(pos.begin(), pos.begin() + 4);
  EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, four, G(), NavAccel(), NormOptions{}); }),
            "norm-lm: 4 positions for the 6 parameters of model m6 (accel); need at least 6 positions");
  // With real placement errors and a prior off the truth the design is still refused.
  Gauss rnd2(4);
  const auto noisy = Synthesize(Table3Plus(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd2);
  const std::string msg =
      Outcome([&] { return NormIterative(Sensor::kAccel, noisy, G(), PriorOf(NavAccel(), G()), NormOptions{}); });
  EXPECT_PRED2(Contains, msg, "accel design");
  EXPECT_PRED2(Contains, msg, "accel scale factor z and bias z");
}

TEST(Design, TableThreeGyroDesignIsRefusedAsWeakWithItsDilutions) {
  Gauss rnd(7);
  const auto pos = Synthesize(Table3Plus(), Triad{PaperFog(), 0}, Triad{NavAccel(), 0}, rnd, 0);
  EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kGyro, pos, Omega(), PaperFog(), NormOptions{}); }),
            "norm-lm: weak gyro design (6 positions, model m6, rank 6 of 6): dilution of scale factor x 35.8, scale "
            "factor y 38, scale factor z 34.5, bias x 25.9, bias y 27.4 and bias z 23.9 exceed max_dilution 10; gyro "
            "scale factor x, scale factor y, scale factor z, bias x, bias y and bias z are poorly separated (dilution "
            "of that combination 76.9). Add positions with the x, y and z axes along the Earth's axis and opposite "
            "to it. For gyros prefer the tilt-aided method. Use --accept-weak-design to solve anyway.");
}

TEST(Design, ForcingAWeakGyroDesignSolvesWithAWarning) {
  Gauss rnd(5);
  const auto pos = Synthesize(Classic6(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  const std::string msg =
      Outcome([&] { return NormLM(Sensor::kGyro, pos, Omega(), PriorOf(PaperFog(), Omega()), NormOptions{}); });
  EXPECT_PRED2(Contains, msg, "norm-lm: weak gyro design (6 positions, model m6, rank 6 of 6): dilution of scale factor x ");
  EXPECT_PRED2(Contains, msg, "For gyros prefer the tilt-aided method. Use --accept-weak-design to solve anyway.");
  NormOptions o;
  o.accept_weak_design = true;
  const TriadCalibration c = NormLM(Sensor::kGyro, pos, Omega(), PriorOf(PaperFog(), Omega()), o);
  ASSERT_FALSE(c.warnings.empty());
  EXPECT_PRED2(Contains, c.warnings[0], "accepted weak design: norm-lm: weak gyro design");
}

// ---- Accuracy against truth --------------------------------------------------
// nσ from the number of checks: 9 cases x 5 seeds x 2 estimators x 6 numbers.
TEST(NormCalibration, EstimatesAreWithinTheSigmaBoundOfTruthOverFiveSeedsAndDesigns) {
  struct Case {
    const char* name;
    std::vector<Matrix3d> design;
    Sensor sensor;
    Triad gyro, accel;
  };
  const Triad fog{PaperFog(), kFogSigma}, quartz{NavAccel(), kQuartzSigma}, mems{MemsAccel(), kMemsAccelSigma};
  const std::vector<Case> cases = {
      {"gyro best6", Best6(), Sensor::kGyro, fog, quartz},      {"gyro cube24", Cube24(), Sensor::kGyro, fog, quartz},
      {"gyro paper24", Paper24(), Sensor::kGyro, fog, quartz},  {"gyro polar6", Polar6(), Sensor::kGyro, fog, quartz},
      {"accel best6", Best6(), Sensor::kAccel, fog, quartz},    {"accel paper24", Paper24(), Sensor::kAccel, fog, quartz},
      {"accel cube24", Cube24(), Sensor::kAccel, fog, quartz},  {"mems accel best6", Best6(), Sensor::kAccel, fog, mems},
      {"mems accel paper24", Paper24(), Sensor::kAccel, fog, mems},
  };
  const double nsig = strapcal::test::SigmaBound(static_cast<int>(cases.size()) * 5 * 2 * 6);
  for (const Case& cs : cases) {
    for (std::uint64_t seed = 11; seed < 16; ++seed) {
      Gauss rnd(seed);
      const auto pos = Synthesize(cs.design, cs.gyro, cs.accel, rnd);
      const bool g = cs.sensor == Sensor::kGyro;
      const double R = g ? Omega() : G();
      const TriadModel& truth = g ? cs.gyro.truth : cs.accel.truth;
      const TriadCalibration c = NormLM(cs.sensor, pos, R, PriorOf(truth, R), NormOptions{});
      EXPECT_TRUE(c.converged()) << cs.name;
      ExpectWithinSigma(c, truth, nsig, std::string(cs.name) + " seed " + std::to_string(seed));
      EXPECT_FALSE(c.model_rejected) << cs.name << " chi2 " << c.chi2 << " dof " << c.dof;
      const TriadCalibration it = NormIterative(cs.sensor, pos, R, PriorOf(truth, R), NormOptions{});
      ExpectWithinSigma(it, truth, nsig, std::string(cs.name) + " iterative seed " + std::to_string(seed));
    }
  }
}

TEST(NormCalibration, IterativeAndLevenbergMarquardtAgreeOnSixPositions) {
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    Gauss rnd(21);
    const auto pos = Synthesize(Best6(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
    const double R = s == Sensor::kGyro ? Omega() : G();
    const TriadModel truth = s == Sensor::kGyro ? PaperFog() : NavAccel();
    const TriadCalibration it = NormIterative(s, pos, R, PriorOf(truth, R), NormOptions{});
    const TriadCalibration lm = NormLM(s, pos, R, PriorOf(truth, R), NormOptions{});
    ASSERT_TRUE(it.converged());
    ASSERT_TRUE(lm.converged());
    for (int i = 0; i < 3; ++i) {
      EXPECT_NEAR(it.scale_factor(i) / lm.scale_factor(i), 1.0, 1e-9) << ToString(s) << i;
      EXPECT_NEAR((it.bias(i) - lm.bias(i)) / (std::abs(lm.scale_factor(i)) * R), 0.0, 1e-9) << ToString(s) << i;
    }
    // The trace records lambda -> 1 and mu -> 0.
    ASSERT_EQ(static_cast<int>(it.trace.size()), it.iterations);
    EXPECT_LT((it.trace.back().lambda.array() - 1).abs().maxCoeff(), 1e-10);
    EXPECT_LE(it.iterations, 5);
    std::cout << "[ iterations ] " << ToString(s) << " best6: norm-iterative " << it.iterations << " ("
              << it.termination << "), norm-lm " << lm.iterations << " (" << lm.termination << ")\n";
    RecordProperty(std::string(ToString(s)) + "_iterative_iterations", it.iterations);
    RecordProperty(std::string(ToString(s)) + "_lm_iterations", lm.iterations);
  }
}

TEST(NormCalibration, ConvergesFromAPriorFivePercentOff) {
  Gauss rnd(23);
  const auto pos = Synthesize(Paper24(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  TriadModel prior = NavAccel();
  prior.scale_factor = prior.scale_factor.cwiseProduct(Vector3d(1.05, 0.95, 1.03));
  prior.bias += Vector3d(0.02, -0.03, 0.01).cwiseProduct(prior.scale_factor) * G();
  const TriadCalibration lm = NormLM(Sensor::kAccel, pos, G(), prior, NormOptions{});
  const TriadCalibration it = NormIterative(Sensor::kAccel, pos, G(), prior, NormOptions{});
  // One seed (the claim is convergence): its 12 truth checks get the bound for 12.
  ExpectWithinSigma(lm, NavAccel(), strapcal::test::SigmaBound(12), "lm from 5 %");
  ExpectWithinSigma(it, NavAccel(), strapcal::test::SigmaBound(12), "iterative from 5 %");
  std::cout << "[ iterations ] accel paper24 from a 5 % prior: norm-iterative " << it.iterations << ", norm-lm "
            << lm.iterations << "\n";
}

TEST(NormCalibration, WithoutStandardErrorsResidualsAreUnweightedAndTheModelCheckIsOff) {
  Gauss rnd(24);
  auto pos = Synthesize(Paper24(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  for (auto& p : pos) p.accel_sem.setZero();
  const TriadCalibration c = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), NormOptions{});
  ExpectWithinSigma(c, NavAccel(), strapcal::test::SigmaBound(6), "unweighted");
  ASSERT_FALSE(c.warnings.empty());
  EXPECT_EQ(c.warnings.back(),
            "no standard errors of the means were given: residuals are unweighted and the chi2 model check is not "
            "available");
  EXPECT_FALSE(c.model_rejected);
  // sigma from the residual scatter: about the true 3.4 ug over 18 degrees of freedom.
  EXPECT_GT(c.bias_sd(0) / std::abs(c.scale_factor(0)), 0.5 * 0.35 * kQuartzSigma);
  EXPECT_LT(c.bias_sd(0) / std::abs(c.scale_factor(0)), 2.0 * 0.35 * kQuartzSigma);
}

TEST(NormCalibration, ScaleFactorSignComesFromThePrior) {
  Gauss rnd(22);
  const auto pos = Synthesize(Best6(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  TriadModel prior = PriorOf(NavAccel(), G());
  const TriadCalibration a = NormLM(Sensor::kAccel, pos, G(), prior, NormOptions{});
  prior.scale_factor(1) *= -1;
  const TriadCalibration b = NormLM(Sensor::kAccel, pos, G(), prior, NormOptions{});
  EXPECT_GT(b.scale_factor(1), 0);
  EXPECT_NEAR(b.scale_factor(1), -a.scale_factor(1), 1e-9 * std::abs(a.scale_factor(1)));
  EXPECT_NEAR(b.bias(1), a.bias(1), 1e-6);
  EXPECT_NEAR(b.chi2, a.chi2, 1e-6 * (1 + a.chi2));
}

// ---- Monte Carlo: spread vs reported sigma and vs CRLB -----------------------
namespace {
struct McStats {
  Vector3d sd_k, sd_b, mean_rep_k, mean_rep_b, crlb_k, crlb_b;
};
McStats RunMonteCarlo(Sensor s, const std::vector<Matrix3d>& design, int trials, std::uint64_t seed) {
  const Triad fog{PaperFog(), kFogSigma}, quartz{NavAccel(), kQuartzSigma};
  const bool g = s == Sensor::kGyro;
  const TriadModel truth = g ? fog.truth : quartz.truth;
  const double R = g ? Omega() : G();
  const Vector3d ref = g ? TestSite().EarthRateEnu() : TestSite().SpecificForceEnu();
  const double sigma = g ? fog.sigma : quartz.sigma;
  Gauss rnd(seed);
  Eigen::ArrayXXd k(trials, 3), b(trials, 3);
  McStats st{};
  st.mean_rep_k.setZero();
  st.mean_rep_b.setZero();
  st.crlb_k.setZero();
  st.crlb_b.setZero();
  for (int t = 0; t < trials; ++t) {
    std::vector<Matrix3d> actual;
    const auto pos = Synthesize(design, fog, quartz, rnd, 1.0, &actual);
    const TriadCalibration c = NormLM(s, pos, R, PriorOf(truth, R), NormOptions{});
    for (int i = 0; i < 3; ++i) {
      k(t, i) = c.scale_factor(i) / truth.scale_factor(i) - 1;
      b(t, i) = c.bias(i) - truth.bias(i);
    }
    st.mean_rep_k += c.scale_factor_sd.cwiseQuotient(truth.scale_factor.cwiseAbs()) / trials;
    st.mean_rep_b += c.bias_sd / trials;
    const auto [ck, cb] = Crlb(actual, ref, sigma, truth.scale_factor);
    st.crlb_k += ck / trials;
    st.crlb_b += cb / trials;
  }
  for (int i = 0; i < 3; ++i) {
    st.sd_k(i) = std::sqrt((k.col(i) - k.col(i).mean()).square().sum() / (trials - 1));
    st.sd_b(i) = std::sqrt((b.col(i) - b.col(i).mean()).square().sum() / (trials - 1));
  }
  return st;
}
// Bounds from the number of trials (RatioSigma), nσ for the 12 ratios of a test.
void CheckMonteCarlo(const McStats& st, const std::string& name, int trials) {
  const double w = strapcal::test::SigmaBound(12) * strapcal::test::RatioSigma(trials);
  for (int i = 0; i < 3; ++i) {
    const double rk = st.sd_k(i) / st.mean_rep_k(i), rb = st.sd_b(i) / st.mean_rep_b(i);
    const double ck = st.sd_k(i) / st.crlb_k(i), cb = st.sd_b(i) / st.crlb_b(i);
    std::cout << "[ monte carlo ] " << name << " axis " << i << ": sd(K)/K " << st.sd_k(i) * 1e6
              << " ppm, reported " << st.mean_rep_k(i) * 1e6 << ", CRLB " << st.crlb_k(i) * 1e6
              << " (MC/reported " << rk << ", MC/CRLB " << ck << "); bias MC/reported " << rb << ", MC/CRLB " << cb
              << "\n";
    for (double r : {rk, rb, ck, cb}) EXPECT_NEAR(r, 1.0, w) << name << " axis " << i;
  }
}
}  // namespace

TEST(NormCalibration, MonteCarloSpreadMatchesReportedSigmaAndCrlbForGyrosOnPolarSix) {
  CheckMonteCarlo(RunMonteCarlo(Sensor::kGyro, Polar6(), 400, 31), "gyro polar6 nav FOG", 400);
}

TEST(NormCalibration, MonteCarloSpreadMatchesReportedSigmaAndCrlbForAccelerometersOnPaper24) {
  CheckMonteCarlo(RunMonteCarlo(Sensor::kAccel, Paper24(), 400, 32), "accel paper24 nav quartz", 400);
}

// ---- Model check -----------------------------------------------------------
TEST(NormCalibration, UnmodelledNonOrthogonalityIsRejectedByChiSquareAndFittedByM9) {
  TriadModel truth = NavAccel();
  const double as = units::kArcsec;
  // Non-orthogonality 20/-15/30 arcsec plus a rotation of 60 arcsec about z (invisible).
  truth.misalignment << 0, 20 * as + 60 * as, -15 * as, -60 * as, 0, 30 * as, 0, 0, 0;
  const TriadModel tri = TriangularEquivalent(truth);
  const double nsig = strapcal::test::SigmaBound(8 * 9);  // 8 seeds, K, B and 3 E
  for (std::uint64_t seed = 41; seed < 49; ++seed) {
    Gauss rnd(seed);
    const auto pos = Synthesize(Paper24(), Triad{PaperFog(), kFogSigma}, Triad{truth, kQuartzSigma}, rnd);
    const TriadCalibration m6 = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), NormOptions{});
    EXPECT_TRUE(m6.model_rejected) << "chi2 " << m6.chi2;
    EXPECT_GT(m6.chi2 / m6.dof, 100);
    EXPECT_LT(m6.chi2_p_value, 1e-10);
    NormOptions o;
    o.model = NormModel::kM9;
    const TriadCalibration m9 = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), o);
    EXPECT_FALSE(m9.model_rejected) << "chi2 " << m9.chi2 << " dof " << m9.dof;
    EXPECT_EQ(m9.dof, 24 - 9);
    ASSERT_TRUE(m9.misalignment && m9.misalignment_sd);
    ExpectWithinSigma(m9, tri, nsig, "m9 seed " + std::to_string(seed));
    for (auto [i, j] : {std::pair{0, 1}, {0, 2}, {1, 2}}) {
      EXPECT_LT(std::abs((*m9.misalignment)(i, j) - tri.misalignment(i, j)), nsig * (*m9.misalignment_sd)(i, j))
          << i << j << ": " << (*m9.misalignment)(i, j) / as << " vs " << tri.misalignment(i, j) / as << " arcsec";
      EXPECT_LT((*m9.misalignment_sd)(i, j), 2 * as);
    }
    std::cout << "[ model check ] m6 chi2/dof " << m6.chi2 / m6.dof << ", m9 chi2/dof " << m9.chi2 / m9.dof
                << ", m9 E sd " << (*m9.misalignment_sd)(0, 1) / as << " arcsec\n";
  }
}

TEST(NormCalibration, M12qRecoversTheQuadraticTermOnPaper24) {
  TriadModel truth = NavAccel();
  truth.misalignment(0, 1) = 20 * units::kArcsec;
  truth.second_order = Vector3d(40, -25, 30) * units::kMicroG / (G() * G());  // 40 ug at 1 g ...
  const TriadModel tri = TriangularEquivalent(truth);
  const double nsig = strapcal::test::SigmaBound(5 * 9);  // 5 seeds, K, B and K2
  for (std::uint64_t seed = 45; seed < 50; ++seed) {
    Gauss rnd(seed);
    const auto pos = Synthesize(Paper24(), Triad{PaperFog(), kFogSigma}, Triad{truth, kQuartzSigma}, rnd);
    NormOptions o;
    o.model = NormModel::kM12q;
    const TriadCalibration c = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), o);
    ASSERT_TRUE(c.second_order && c.second_order_sd);
    ExpectWithinSigma(c, tri, nsig, "m12q seed " + std::to_string(seed));
    for (int i = 0; i < 3; ++i) {
      EXPECT_LT(std::abs((*c.second_order)(i) - truth.second_order(i)), nsig * (*c.second_order_sd)(i)) << i;
      EXPECT_LT((*c.second_order_sd)(i), 0.3 * std::abs(truth.second_order(i))) << i;
    }
    EXPECT_FALSE(c.model_rejected) << "seed " << seed;
  }
}

// ---- Tilt-aided gyro -----------------------------------------------------------
TEST(NormTiltAided, TableThreeDesignGivesHundredsOfPpmWherePlainNormGivesPercent) {
  const Triad fog{PaperFog(), kFogSigma}, quartz{NavAccel(), kQuartzSigma};
  for (std::uint64_t seed = 51; seed < 56; ++seed) {
    Gauss rnd(seed);
    // Accelerometers calibrated first, on their own good design.
    const auto apos = Synthesize(Best6(), fog, quartz, rnd);
    const TriadCalibration accel = NormLM(Sensor::kAccel, apos, G(), PriorOf(NavAccel(), G()), NormOptions{});
    const auto pos = Synthesize(Table3Plus(), fog, quartz, rnd);
    const TriadModel prior = PriorOf(PaperFog(), Omega());
    const TriadCalibration t = TiltAidedGyro(pos, accel, TestSite(), prior, NormOptions{});
    EXPECT_TRUE(t.converged());
    ExpectWithinSigma(t, PaperFog(), strapcal::test::SigmaBound(5 * 6), "tilt-aided seed " + std::to_string(seed));
    EXPECT_EQ(t.dof, 12 - 6);
    NormOptions forced;
    forced.accept_weak_design = true;
    const TriadCalibration n = NormLM(Sensor::kGyro, pos, Omega(), prior, forced);
    for (int i = 0; i < 3; ++i) {
      const double st = t.scale_factor_sd(i) / std::abs(t.scale_factor(i));
      const double sn = n.scale_factor_sd(i) / std::abs(n.scale_factor(i));
      EXPECT_GT(st, 1e-4) << i;
      EXPECT_LT(st, 1e-3) << i;
      EXPECT_GT(sn, 1e-2) << i;
      EXPECT_LT(sn, 1e-1) << i;
      if (seed == 51)
        std::cout << "[ tilt-aided ] axis " << i << ": sd(K)/K tilt-aided " << st * 1e6 << " ppm, plain norm "
                  << sn * 1e6 << " ppm; bias sd tilt-aided "
                  << units::RadpsToDegph(t.bias_sd(i) / std::abs(t.scale_factor(i))) << " deg/h\n";
    }
    EXPECT_PRED2(Contains, Outcome([&] { return NormLM(Sensor::kGyro, pos, Omega(), prior, NormOptions{}); }), "norm-lm: weak gyro design");
  }
}

TEST(NormTiltAided, MonteCarloSpreadMatchesReportedSigma) {
  const Triad fog{PaperFog(), kFogSigma}, quartz{NavAccel(), kQuartzSigma};
  const int trials = 300;
  Gauss rnd(61);
  const auto apos = Synthesize(Best6(), fog, quartz, rnd);
  const TriadCalibration accel = NormLM(Sensor::kAccel, apos, G(), PriorOf(NavAccel(), G()), NormOptions{});
  Eigen::ArrayXXd k(trials, 3);
  Vector3d rep = Vector3d::Zero();
  for (int t = 0; t < trials; ++t) {
    const auto pos = Synthesize(Table3Plus(), fog, quartz, rnd);
    const TriadCalibration c = TiltAidedGyro(pos, accel, TestSite(), PriorOf(PaperFog(), Omega()), NormOptions{});
    for (int i = 0; i < 3; ++i) k(t, i) = c.scale_factor(i) / PaperFog().scale_factor(i) - 1;
    rep += c.scale_factor_sd.cwiseQuotient(c.scale_factor.cwiseAbs()) / trials;
  }
  for (int i = 0; i < 3; ++i) {
    const double sd = std::sqrt((k.col(i) - k.col(i).mean()).square().sum() / (trials - 1));
    std::cout << "[ tilt-aided mc ] axis " << i << ": MC sd " << sd * 1e6 << " ppm, mean reported " << rep(i) * 1e6
              << " ppm, ratio " << sd / rep(i) << "\n";
    EXPECT_NEAR(sd / rep(i), 1.0, strapcal::test::SigmaBound(3) * strapcal::test::RatioSigma(trials)) << i;
  }
}

TEST(NormTiltAided, M9FitsATriangularGyroNonOrthogonalityOnCube24) {
  // The gyro triad's triangular frame must coincide with the accelerometer
  // (body) frame here: a rotation between the triads is not modelled.
  TriadModel truth = PaperFog();
  truth.misalignment(0, 1) = 300 * units::kArcsec;
  truth.misalignment(0, 2) = -200 * units::kArcsec;
  truth.misalignment(1, 2) = 250 * units::kArcsec;
  const Triad fog{truth, kFogSigma}, quartz{NavAccel(), kQuartzSigma};
  const double nsig = strapcal::test::SigmaBound(5 * 9);  // 5 seeds, K, B and 3 E
  for (std::uint64_t seed = 63; seed < 68; ++seed) {
    Gauss rnd(seed);
    const auto apos = Synthesize(Best6(), fog, quartz, rnd);
    const TriadCalibration accel = NormLM(Sensor::kAccel, apos, G(), PriorOf(NavAccel(), G()), NormOptions{});
    const auto pos = Synthesize(Cube24(), fog, quartz, rnd);
    NormOptions o;
    o.model = NormModel::kM9;
    const TriadCalibration c = TiltAidedGyro(pos, accel, TestSite(), PriorOf(PaperFog(), Omega()), o);
    ASSERT_TRUE(c.misalignment && c.misalignment_sd);
    ExpectWithinSigma(c, truth, nsig, "tilt-aided m9 seed " + std::to_string(seed));
    for (auto [i, j] : {std::pair{0, 1}, {0, 2}, {1, 2}})
      EXPECT_LT(std::abs((*c.misalignment)(i, j) - truth.misalignment(i, j)), nsig * (*c.misalignment_sd)(i, j))
          << "seed " << seed << " E" << i << j;
    EXPECT_EQ(c.dof, 48 - 9);
    EXPECT_FALSE(c.model_rejected) << "seed " << seed;
  }
}

TEST(NormTiltAided, MemsGyroNoiseAboveATenthOfEarthRateIsWarned) {
  TriadModel mems = PaperFog();
  const double sigma = 0.15 * Omega();
  Gauss rnd(62);
  const auto pos = Synthesize(Cube24(), Triad{mems, sigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  NormOptions o;
  o.accept_weak_design = true;
  const TriadCalibration c = NormLM(Sensor::kGyro, pos, Omega(), PriorOf(mems, Omega()), o);
  bool found = false;
  for (const auto& w : c.warnings)
    if (w.find("gyro noise sigma_eff/Omega = 0.15 > 0.1") != std::string::npos) found = true;
  EXPECT_TRUE(found);
}

// ---- Error paths -------------------------------------------------------------
TEST(NormCalibration, ErrorPathsGiveActionableMessages) {
  Gauss rnd(71);
  const auto pos = Synthesize(Best6(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  TriadModel prior = PriorOf(NavAccel(), G());
  {
    TriadModel bad = prior;
    bad.scale_factor(1) = 0;
    EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, pos, G(), bad, NormOptions{}); }),
              "norm-lm: prior accel scale factor y = 0 (counts per m/s^2); expected a finite non-zero value whose "
              "sign is that of the sensor (the norm cannot see the sign)");
    bad.scale_factor(1) = std::numeric_limits<double>::infinity();
    EXPECT_EQ(Outcome([&] { return NormIterative(Sensor::kAccel, pos, G(), bad, NormOptions{}); }),
              "norm-iterative: prior accel scale factor y = inf (counts per m/s^2); expected a finite non-zero "
              "value whose sign is that of the sensor (the norm cannot see the sign)");
  }
  {
    auto p = pos;
    p[2].accel(2) = std::numeric_limits<double>::quiet_NaN();
    EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, p, G(), prior, NormOptions{}); }),
              "norm-lm: position 3 \"NUE\": accel mean z = nan (counts); expected a finite number");
  }
  {
    const std::vector<PositionMean> five(pos.begin(), pos.begin() + 5);
    EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kGyro, five, Omega(), PaperFog(), NormOptions{}); }),
              "norm-lm: 5 positions for the 6 parameters of model m6 (gyro); need at least 6 positions");
    NormOptions o;
    o.model = NormModel::kM9;
    EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, pos, G(), prior, o); }),
              "norm-lm: 6 positions for the 9 parameters of model m9 (accel); need at least 9 positions");
    EXPECT_EQ(Outcome([&] { return NormIterative(Sensor::kAccel, pos, G(), prior, o); }),
              "norm-iterative: model m9 is not supported; the paper's iteration fits m6 only (use NormLM)");
    const std::vector<PositionMean> two(pos.begin(), pos.begin() + 2);
    TriadCalibration accel;
    accel.scale_factor = NavAccel().scale_factor;
    accel.bias = NavAccel().bias;
    EXPECT_EQ(Outcome([&] { return TiltAidedGyro(two, accel, TestSite(), PaperFog(), NormOptions{}); }),
              "tilt-aided: 2 positions give 4 equations for the 6 parameters of model m6 (gyro); need at least 3 "
              "positions");
  }
  EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, pos, -9.8, prior, NormOptions{}); }),
            "norm-lm: reference = -9.8 (m/s^2); expected a finite value > 0 (g for accelerometers, Omega for gyros)");
  {
    NormOptions o;
    o.max_iterations = 1;
    const std::string m = Outcome([&] { return NormLM(Sensor::kAccel, pos, G(), prior, o); });
    EXPECT_PRED2(Contains, m, "norm-lm: no convergence: NO_CONVERGENCE (1 iterations, max relative step ");
    EXPECT_PRED2(Contains, m, "> 1e-10)");
    const std::string mi = Outcome([&] { return NormIterative(Sensor::kAccel, pos, G(), prior, o); });
    EXPECT_PRED2(Contains, mi, "norm-iterative: no convergence: NO_CONVERGENCE (1 iterations, max|lambda-1| ");
    // The last iterate is kept, with the status.
    const TriadCalibration c = NormLM(Sensor::kAccel, pos, G(), prior, o);
    EXPECT_EQ(c.status, CalibrationStatus::kNoConvergence);
    EXPECT_EQ(c.iterations, 1);
  }
  {
    // z always horizontal: the z scale factor is unseen. Refused; accepted, the
    // iteration finds no real lambda for z (status kFailed).
    const auto hz = Synthesize(FromLetters({"UNW", "DNE", "NUE", "EDN", "USE", "DSW"}), Triad{PaperFog(), 0},
                               Triad{NavAccel(), 0}, rnd, 0);
    EXPECT_EQ(Outcome([&] { return NormLM(Sensor::kAccel, hz, G(), NavAccel(), NormOptions{}); }),
              "norm-lm: singular accel design (6 positions, model m6, rank 4 of 6): accel scale factor z cannot be "
              "seen; accel bias z cannot be seen. Add positions with the z axis up (e.g. ENU) and down (e.g. NED). "
              "Use --accept-weak-design to solve anyway.");
    NormOptions o;
    o.accept_weak_design = true;
    EXPECT_EQ(Outcome([&] { return NormIterative(Sensor::kAccel, hz, G(), NavAccel(), o); }),
              "norm-iterative: no real lambda at iteration 1: RES_z = 0 <= 0; the prior is too far from the truth "
              "or the design cannot separate the accel scale factors (see the dilutions)");
  }
}

// ---- Result I/O ----------------------------------------------------------------
namespace {
void ExpectSame(const TriadCalibration& a, const TriadCalibration& b) {
  EXPECT_EQ(a.sensor, b.sensor);
  EXPECT_EQ(a.model, b.model);
  EXPECT_EQ(a.scale_factor, b.scale_factor);
  EXPECT_EQ(a.bias, b.bias);
  EXPECT_EQ(a.scale_factor_sd, b.scale_factor_sd);
  EXPECT_EQ(a.bias_sd, b.bias_sd);
  EXPECT_EQ(a.misalignment.has_value(), b.misalignment.has_value());
  if (a.misalignment && b.misalignment) EXPECT_EQ(*a.misalignment, *b.misalignment);
  if (a.misalignment_sd && b.misalignment_sd) EXPECT_EQ(*a.misalignment_sd, *b.misalignment_sd);
  EXPECT_EQ(a.second_order.has_value(), b.second_order.has_value());
  if (a.second_order && b.second_order) EXPECT_EQ(*a.second_order, *b.second_order);
  if (a.second_order_sd && b.second_order_sd) EXPECT_EQ(*a.second_order_sd, *b.second_order_sd);
  EXPECT_EQ(a.converged(), b.converged());
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_EQ(a.termination, b.termination);
  ASSERT_EQ(a.trace.size(), b.trace.size());
  for (std::size_t i = 0; i < a.trace.size(); ++i) {
    EXPECT_EQ(a.trace[i].lambda, b.trace[i].lambda);
    EXPECT_EQ(a.trace[i].mu, b.trace[i].mu);
    EXPECT_EQ(a.trace[i].rms_norm_error, b.trace[i].rms_norm_error);
  }
  ASSERT_EQ(a.residuals.size(), b.residuals.size());
  for (std::size_t i = 0; i < a.residuals.size(); ++i) {
    EXPECT_EQ(a.residuals[i].label, b.residuals[i].label);
    EXPECT_EQ(a.residuals[i].norm_before, b.residuals[i].norm_before);
    EXPECT_EQ(a.residuals[i].norm_after, b.residuals[i].norm_after);
    EXPECT_EQ(a.residuals[i].sigma, b.residuals[i].sigma);
    EXPECT_EQ(a.residuals[i].extra, b.residuals[i].extra);
  }
  EXPECT_EQ(a.chi2, b.chi2);
  EXPECT_EQ(a.dof, b.dof);
  EXPECT_EQ(a.chi2_p_value, b.chi2_p_value);
  EXPECT_EQ(a.model_rejected, b.model_rejected);
  EXPECT_EQ(a.parameter_names, b.parameter_names);
  EXPECT_EQ(a.covariance, b.covariance);
  EXPECT_EQ(a.dilution, b.dilution);
  EXPECT_EQ(a.condition_number, b.condition_number);
  EXPECT_EQ(a.warnings, b.warnings);
}
}  // namespace

TEST(CalibrationResult, JsonRoundTripPreservesEveryNumber) {
  Gauss rnd(81);
  const Triad fog{PaperFog(), kFogSigma}, quartz{NavAccel(), kQuartzSigma};
  const auto pos = Synthesize(Paper24(), fog, quartz, rnd);
  NormOptions o;
  o.model = NormModel::kM12q;
  CalibrationResult r;
  r.method = "norm-lm";
  r.site = TestSite();
  r.source = "sessions/run1";
  r.accel = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), o);
  r.gyro = TiltAidedGyro(pos, *r.accel, TestSite(), PriorOf(PaperFog(), Omega()), NormOptions{});
  r.gyro->warnings.push_back("a warning with \"quotes\"");
  r.gyro->condition_number = std::numeric_limits<double>::infinity();
  r.warnings.push_back("top-level warning");
  const std::string text = ToJson(r);
  EXPECT_PRED2(Contains, text, "\"format\": \"strapcal-calibration\"");
  const CalibrationResult back = CalibrationFromJson(text, "cal.json");
  EXPECT_EQ(back.method, r.method);
  EXPECT_EQ(back.source, r.source);
  EXPECT_EQ(back.site.latitude_deg, r.site.latitude_deg);
  EXPECT_EQ(back.site.height_m, r.site.height_m);
  EXPECT_EQ(back.site.gravity_mps2, r.site.gravity_mps2);
  EXPECT_EQ(back.site.earth_rate_radps, r.site.earth_rate_radps);
  EXPECT_EQ(back.site.gravity_measured, r.site.gravity_measured);
  EXPECT_EQ(back.warnings, r.warnings);
  ASSERT_TRUE(back.gyro && back.accel);
  ExpectSame(*back.gyro, *r.gyro);
  ExpectSame(*back.accel, *r.accel);
  EXPECT_EQ(ToJson(back), text);
}

TEST(CalibrationResult, LoadCalibrationReadsWhatToJsonWrote) {
  CalibrationResult r;
  r.method = "norm-iterative";
  r.site = TestSite();
  TriadCalibration t;
  t.scale_factor = NavAccel().scale_factor;
  r.accel = t;
  const std::string file = ::testing::TempDir() + "strapcal_norm_cal_test.json";
  WriteFileAtomic(file, ToJson(r));
  const CalibrationResult back = LoadCalibration(file);
  EXPECT_EQ(back.method, "norm-iterative");
  ASSERT_TRUE(back.accel);
  EXPECT_FALSE(back.gyro);
  EXPECT_EQ(back.accel->scale_factor, t.scale_factor);
  EXPECT_EQ(back.accel->covariance.size(), 0);
  std::remove(file.c_str());
}

TEST(CalibrationResult, ParserNamesTheFileAndTheField) {
  EXPECT_EQ(ThrownMessage([] { CalibrationFromJson("{\"format\": \"other\"}", "cal.json"); }),
            "cal.json: field \"format\": expected \"strapcal-calibration\", got \"other\"");
  EXPECT_EQ(ThrownMessage([] {
              CalibrationFromJson(
                  "{\"format\": \"strapcal-calibration\", \"version\": 1, \"method\": \"norm-lm\", \"site\": "
                  "{\"latitude_deg\": 1, \"height_m\": 0, \"gravity_mps2\": 9.8}, \"accel\": {\"model\": \"m6\", "
                  "\"scale_factor\": [1, 2]}}",
                  "cal.json");
            }),
            "cal.json: field \"accel.scale_factor\": expected 3 numbers, got 2");
  EXPECT_EQ(ThrownMessage([] {
              CalibrationFromJson("{\"format\": \"strapcal-calibration\", \"version\": 2}", "cal.json");
            }),
            "cal.json: field \"version\": unsupported version 2; expected 1");
  EXPECT_PRED2(Contains, ThrownMessage([] { CalibrationFromJson("{oops", "cal.json"); }), "cal.json:1:2: not valid JSON");
}

TEST(CalibrationResult, ReportsShowConvergenceUnitsAndModelCheck) {
  Gauss rnd(82);
  const auto pos = Synthesize(Best6(), Triad{PaperFog(), kFogSigma}, Triad{NavAccel(), kQuartzSigma}, rnd);
  CalibrationResult r;
  r.method = "norm-lm";
  r.site = TestSite();
  r.accel = NormLM(Sensor::kAccel, pos, G(), PriorOf(NavAccel(), G()), NormOptions{});
  r.gyro = NormIterative(Sensor::kGyro, pos, Omega(), PriorOf(PaperFog(), Omega()), NormOptions{});
  const std::string brief = r.BriefReport();
  EXPECT_PRED2(Contains, brief, "norm-lm accel m6: 6 positions, ");
  EXPECT_PRED2(Contains, brief, "CONVERGENCE (");
  const std::string full = r.FullReport();
  EXPECT_PRED2(Contains, full, "sd (ppm)");
  EXPECT_PRED2(Contains, full, "B (deg/h)");
  EXPECT_PRED2(Contains, full, "B (ug)");
  EXPECT_PRED2(Contains, full, "chi2 = ");
  EXPECT_PRED2(Contains, full, "dilutions (normalized)");
  std::cout << brief << full;
}

TEST(NormCalibration, APriorsMisalignmentSpreadIsReadInRadiansAndBadSpreadsAreRefusedNamingTheField) {
  const std::string head = R"({"accel": {"scale_factor": [1, 1, 1], "bias": [0, 0, 0], "misalignment_sd": )";
  // One number: every off-diagonal angle; the diagonal stays 0. Written back only when not 0.
  const ImuModel m = ImuModelFromJsonText(head + "0.005}}", "p.json");
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(m.accel.misalignment_sd(r, c), r == c ? 0.0 : 0.005);
  EXPECT_NE(TriadToJson(m.accel).find("misalignment_sd"), std::string::npos);
  EXPECT_EQ(TriadToJson(m.gyro).find("misalignment_sd"), std::string::npos);
  const ImuModel full = ImuModelFromJsonText(head + "[[0, 0.001, 0.002], [0.003, 0, 0.004], [0.005, 0.006, 0]]}}", "p.json");
  EXPECT_EQ(full.accel.misalignment_sd(2, 1), 0.006);
  for (const auto& [bad, says] : std::vector<std::pair<std::string, std::string>>{
           {"-0.001", "expected a spread >= 0 (rad)"},
           {"[[0.001, 0, 0], [0, 0, 0], [0, 0, 0]]", "expected 0 (the diagonal"},
           {"0.3", "at most 0.1 rad"},
           {"[1, 2]", "or a 3x3 array (rad)"},
           {"\"0.3 deg\"", "or a 3x3 array (rad)"}}) {
    try {
      ImuModelFromJsonText(head + bad + "}}", "p.json");
      ADD_FAILURE() << bad << " was accepted";
    } catch (const Error& e) {
      EXPECT_PRED2(Contains, std::string(e.what()), "p.json: accel.misalignment_sd") << e.what();
      EXPECT_PRED2(Contains, std::string(e.what()), says) << e.what();
    }
  }
}

TEST(NormCalibration, EachPresetsNominalGivesTheMisalignmentSpreadItsUnitsAreDrawnWith) {
  // The presets' nominal gives the spread each unit's misalignment angles are drawn with
  // (docs/theory.md §15.9): the truth itself has none (it has the drawn angles).
  const ImuPreset mems = MakeImuPreset("mems", 3), nav = MakeImuPreset("nav-fog", 3);
  EXPECT_NEAR(mems.nominal.accel.misalignment_sd(0, 1), 0.3 * units::kDeg, 1e-15);
  EXPECT_NEAR(nav.nominal.gyro.misalignment_sd(2, 0), 20 * units::kArcsec, 1e-15);
  EXPECT_EQ(mems.nominal.accel.misalignment_sd(1, 1), 0.0);
  EXPECT_TRUE(mems.truth.accel.misalignment_sd.isZero(0));
}

TEST(NormLM, MisalignmentM6LeavesOutOnAxisAlignedRestsLosesItsMeanAndIsCarriedInSigma) {
  // Six axis-aligned rests, noise 1e-7 m/s² (so σ is the misalignment's alone), units whose six
  // angles are drawn with 0.3 deg, m6 (docs/theory.md §15.9 (64)-(65)): each K_i moves by
  // ½ Σ_j E_ji², mean σ_E² and spread σ_E². After the mean is removed, z = (K̂ − K)/σ is
  // Exp(1) − 1 on each axis: mean 0, rms 1 (E z⁴ = 9). The biases see no misalignment.
  const double sd_e = 0.3 * units::kDeg;
  const int units_n = 2000;
  Gauss rnd(2028);
  NormOptions o;
  o.model = NormModel::kM6;
  double z_sum = 0, z2 = 0;
  int m = 0;
  for (int u = 0; u < units_n; ++u) {
    Triad accel{MemsAccel(), 1e-7}, gyro{PaperFog(), 1e-9};
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        if (r != c) accel.truth.misalignment(r, c) = sd_e * rnd();
    const auto means = Synthesize(Best6(), gyro, accel, rnd, /*perturb=*/0.0);
    TriadModel prior = PriorOf(accel.truth, G());
    prior.misalignment_sd.setConstant(sd_e);
    prior.misalignment_sd.diagonal().setZero();
    const TriadCalibration c = NormLM(Sensor::kAccel, means, G(), prior, o);
    ASSERT_TRUE(c.converged()) << c.message;
    for (int i = 0; i < 3; ++i) {
      const double z = (c.scale_factor(i) - accel.truth.scale_factor(i)) / c.scale_factor_sd(i);
      z_sum += z;
      z2 += z * z;
      ++m;
      // The bias's σ is the noise's (~1e-7 m/s² in counts): the misalignment does not reach it.
      EXPECT_LT(std::abs(c.bias(i) - accel.truth.bias(i)), 1e-4 * std::abs(accel.truth.scale_factor(i))) << i;
    }
  }
  const double mean_z = z_sum / m, rms_z = std::sqrt(z2 / m);
  std::printf("m6 on six aligned rests, misaligned units: mean z %.3f, rms z %.3f over %d scale factors\n", mean_z,
              rms_z, m);
  EXPECT_NEAR(mean_z, 0.0, test::SigmaBound(2) / std::sqrt(m));
  // sd of the mean of z² is √(8/m); of its root, half that.
  EXPECT_NEAR(rms_z, 1.0, test::SigmaBound(2) * std::sqrt(8.0 / m) / 2);
}
