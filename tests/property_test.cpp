// Property tests (rapidcheck): for random but valid IMU parameters, designs
// and files, calibrate(simulate(truth)) recovers truth within the reported
// sigma, the error model and a calibration invert each other, and every
// reader gives back what its writer wrote. Each property runs 100 random
// cases from a fixed seed (override: RC_PARAMS="seed=N max_success=M").
#include <gtest/gtest.h>
#include <rapidcheck.h>
#include <rapidcheck/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_csv.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/session.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using namespace strapcal;
using Eigen::Matrix3d;
using Eigen::Vector3d;

namespace {

// Reproducible CI: a fixed seed unless the caller chose one.
[[maybe_unused]] const bool kSeeded = [] { return ::setenv("RC_PARAMS", "seed=20261213", /*overwrite=*/0) == 0; }();

// ---- Generators (values, not rapidcheck's arbitrary doubles: those include ±1e308) ----
double Uniform(double lo, double hi) {
  const int k = *rc::gen::inRange(0, 1 << 24);
  return lo + (hi - lo) * (k / static_cast<double>(1 << 24));
}
double LogUniform(double lo, double hi) { return std::exp(Uniform(std::log(lo), std::log(hi))); }
double Sign() { return *rc::gen::element(-1.0, 1.0); }
Vector3d UniformVec(double lo, double hi) { return {Uniform(lo, hi), Uniform(lo, hi), Uniform(lo, hi)}; }
Matrix3d Misalignment(double max_rad) {
  Matrix3d e = Matrix3d::Zero();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) e(i, j) = Uniform(-max_rad, max_rad);
  return e;
}
// A triad with signed scale factors of any magnitude from 1 to 1e6 counts per unit.
TriadModel RandomTriad(double reference, double max_misalignment_rad) {
  TriadModel m;
  for (int i = 0; i < 3; ++i) m.scale_factor(i) = Sign() * LogUniform(1.0, 1e6);
  m.bias = m.scale_factor.cwiseProduct(UniformVec(-0.02, 0.02)) * reference;
  m.misalignment = Misalignment(max_misalignment_rad);
  return m;
}

std::vector<Matrix3d> FromLetters(const std::vector<std::string>& l) {
  std::vector<Matrix3d> out;
  for (const auto& s : l) out.push_back(OrientationFromLetters(s));
  return out;
}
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
// Designs on which the m6 norm problem is well posed (24 positions: cube24 or paper24).
std::vector<Matrix3d> RandomDesign(bool twenty_four) {
  const int which = twenty_four ? *rc::gen::inRange(1, 3) : *rc::gen::inRange(0, 3);
  if (which == 0) return FromLetters({"ENU", "ESD", "NUE", "SDE", "UEN", "DES"});  // best6
  if (which == 1) return Cube24();
  return Paper24();
}

// Position means of `truth` on `design` (each attitude off by up to 1 deg: a
// norm method does not need it), with white noise sigma (input units) on each
// mean and that sigma as the standard error. The reference vector in ENU is
// gravity (accelerometers) or Earth rate (gyros).
std::vector<PositionMean> Synthesize(Sensor sensor, const TriadModel& truth, const std::vector<Matrix3d>& design,
                                     double sigma, std::uint64_t seed) {
  const Site site = Site::At(43.88, 220.0);
  const Vector3d ref = sensor == Sensor::kAccel ? site.SpecificForceEnu() : site.EarthRateEnu();
  test::Normal n01(seed);
  std::vector<PositionMean> out;
  for (std::size_t k = 0; k < design.size(); ++k) {
    const Vector3d tilt(n01(), n01(), n01());
    const Matrix3d c = SmallRotation(tilt.normalized() * 0.5 * units::kDeg) * design[k];
    const Vector3d u = c.transpose() * ref;
    const Vector3d noise(n01(), n01(), n01());
    const Vector3d y = truth.Output(u, Vector3d::Zero()) + truth.scale_factor.cwiseProduct(sigma * noise);
    PositionMean pm;
    pm.label = "p" + std::to_string(k);
    (sensor == Sensor::kAccel ? pm.accel : pm.gyro) = y;
    (sensor == Sensor::kAccel ? pm.accel_sem : pm.gyro_sem) = truth.scale_factor.cwiseAbs() * sigma;
    pm.n_samples = 1000;
    out.push_back(pm);
  }
  return out;
}

TriadModel PriorOf(const TriadModel& truth, double reference) {
  TriadModel p;
  p.scale_factor = truth.scale_factor.cwiseProduct(Vector3d::Ones() + UniformVec(-2e-3, 2e-3));
  p.bias = truth.bias + truth.scale_factor.cwiseProduct(UniformVec(-2e-3, 2e-3)) * reference;
  return p;
}

void AssertWithinSigma(const TriadCalibration& c, const TriadModel& truth, double nsig) {
  for (int i = 0; i < 3; ++i) {
    RC_ASSERT(std::abs(c.scale_factor(i) - truth.scale_factor(i)) <= nsig * c.scale_factor_sd(i));
    RC_ASSERT(std::abs(c.bias(i) - truth.bias(i)) <= nsig * c.bias_sd(i));
  }
}

// How many reported sigma an estimate may be off. On 6 positions (no
// redundancy) the sigma is the a-priori one, Gaussian: 5 sigma, a 6e-7 event.
// On 24 positions it is scaled by the residual scatter with 18 degrees of
// freedom, so the error over sigma is Student-t(18): 5 would fail 1e-4 of the
// checks; 6.5 is a 4e-6 event there.
double Bound(std::size_t positions) { return positions <= 6 ? 5.0 : 6.5; }

bool Near(const Vector3d& a, const Vector3d& b, double rel) {
  return (a - b).norm() <= rel * std::max(1.0, b.norm());
}

}  // namespace

// ---- calibrate(simulate(truth)) recovers truth within Bound() reported sigma --------------------------------------

RC_GTEST_PROP(PropertyNormLM, RecoversRandomAccelerometerScaleFactorsAndBiasesWithinFiveSigma, ()) {
  const double g = Site::At(43.88, 220.0).gravity_mps2;
  const TriadModel truth = RandomTriad(g, 0.0);
  const double sigma = g * LogUniform(1e-6, 3e-4);
  const auto design = RandomDesign(false);
  const auto pos = Synthesize(Sensor::kAccel, truth, design, sigma, *rc::gen::arbitrary<std::uint32_t>());
  const TriadCalibration c = NormLM(Sensor::kAccel, pos, g, PriorOf(truth, g), NormOptions{});
  RC_ASSERT(c.converged());
  AssertWithinSigma(c, truth, Bound(design.size()));
}

RC_GTEST_PROP(PropertyNormIterative, RecoversRandomAccelerometerScaleFactorsAndBiasesWithinFiveSigma, ()) {
  const double g = Site::At(43.88, 220.0).gravity_mps2;
  const TriadModel truth = RandomTriad(g, 0.0);
  const double sigma = g * LogUniform(1e-6, 3e-4);
  const auto design = RandomDesign(false);
  const auto pos = Synthesize(Sensor::kAccel, truth, design, sigma, *rc::gen::arbitrary<std::uint32_t>());
  const TriadCalibration c = NormIterative(Sensor::kAccel, pos, g, PriorOf(truth, g), NormOptions{});
  RC_ASSERT(c.converged());
  AssertWithinSigma(c, truth, Bound(design.size()));
}

RC_GTEST_PROP(PropertyNormLM, RecoversRandomGyroScaleFactorsAndBiasesWithinFiveSigmaOnTwentyFourPositions, ()) {
  const Site site = Site::At(43.88, 220.0);
  const double omega = site.earth_rate_radps;
  const TriadModel truth = RandomTriad(omega, 0.0);
  const double sigma = omega * LogUniform(1e-5, 1e-3);
  const auto design = RandomDesign(true);
  const auto pos = Synthesize(Sensor::kGyro, truth, design, sigma, *rc::gen::arbitrary<std::uint32_t>());
  const TriadCalibration c = NormLM(Sensor::kGyro, pos, omega, PriorOf(truth, omega), NormOptions{});
  RC_ASSERT(c.converged());
  AssertWithinSigma(c, truth, Bound(design.size()));
}

// ---- apply(calibration) inverts the error model -------------------------------------

RC_GTEST_PROP(PropertyTriadModel, InputOfOutputGivesBackTheTrueInput, ()) {
  const TriadModel m = RandomTriad(10.0, 0.02);
  const Vector3d u = UniformVec(-50, 50);
  RC_ASSERT(Near(m.Input(m.Output(u, Vector3d::Zero())), u, 1e-9));
}

RC_GTEST_PROP(PropertyNormLM, AppliedM9CalibrationOfNoiselessMeansGivesTheTrueInput, ()) {
  // A triangular (norm-identifiable) truth, noiseless means on paper24:
  // the estimate's K, B, E applied to an output must give the true input back.
  const double g = Site::At(43.88, 220.0).gravity_mps2;
  TriadModel truth = RandomTriad(g, 0.0);
  truth.misalignment(0, 1) = Uniform(-5e-3, 5e-3);
  truth.misalignment(0, 2) = Uniform(-5e-3, 5e-3);
  truth.misalignment(1, 2) = Uniform(-5e-3, 5e-3);
  truth = TriangularEquivalent(truth);
  const auto pos = Synthesize(Sensor::kAccel, truth, Paper24(), 0.0, 1);  // m9 needs the 45-deg tilts
  std::vector<PositionMean> with_sem = pos;
  for (auto& p : with_sem) p.accel_sem = truth.scale_factor.cwiseAbs() * 1e-6 * g;  // weights only
  NormOptions o;
  o.model = NormModel::kM9;
  const TriadCalibration c = NormLM(Sensor::kAccel, with_sem, g, PriorOf(truth, g), o);
  RC_ASSERT(c.converged());
  RC_ASSERT(c.misalignment.has_value());
  TriadModel applied;
  applied.scale_factor = c.scale_factor;
  applied.bias = c.bias;
  applied.misalignment = *c.misalignment;
  const Vector3d u = UniformVec(-2 * g, 2 * g);
  RC_ASSERT(Near(applied.Input(truth.Output(u, Vector3d::Zero())), u, 1e-7));
}

// ---- reading what we wrote gives back the same values -------------------------------

RC_GTEST_PROP(PropertyCalibrationJson, ReadingWhatToJsonWroteGivesBackEveryNumber, ()) {
  CalibrationResult r;
  r.method = *rc::gen::element<std::string>("norm-lm", "norm-iterative", "tilt-aided", "rate");
  r.site = Site::At(Uniform(-89, 89), Uniform(-100, 3000));
  r.source = "dir/\"quoted\" ü";
  TriadCalibration t;
  t.sensor = Sensor::kAccel;
  t.scale_factor = UniformVec(-1e6, 1e6);
  t.bias = UniformVec(-1e4, 1e4);
  t.scale_factor_sd = UniformVec(0, 1e2);
  t.bias_sd = UniformVec(0, 1e1);
  if (*rc::gen::arbitrary<bool>()) {
    t.misalignment = Misalignment(0.01);
    t.misalignment_sd = Misalignment(1e-4).cwiseAbs();
  }
  t.status = static_cast<CalibrationStatus>(*rc::gen::inRange(0, 6));
  if (!t.converged()) t.message = "why \"not\"";
  t.iterations = *rc::gen::inRange(0, 300);
  t.chi2 = Uniform(0, 100);
  t.dof = *rc::gen::inRange(0, 30);
  t.warnings = {"a warning with \"quotes\""};
  r.accel = t;
  const CalibrationResult back = CalibrationFromJson(ToJson(r), "roundtrip.json");
  RC_ASSERT(back.method == r.method);
  RC_ASSERT(back.source == r.source);
  RC_ASSERT(back.site.latitude_deg == r.site.latitude_deg);
  RC_ASSERT(back.site.gravity_mps2 == r.site.gravity_mps2);
  RC_ASSERT(back.accel.has_value());
  RC_ASSERT(!back.gyro.has_value());
  const TriadCalibration& b = *back.accel;
  RC_ASSERT(b.scale_factor == t.scale_factor);
  RC_ASSERT(b.bias == t.bias);
  RC_ASSERT(b.scale_factor_sd == t.scale_factor_sd);
  RC_ASSERT(b.bias_sd == t.bias_sd);
  RC_ASSERT(b.misalignment.has_value() == t.misalignment.has_value());
  if (t.misalignment) RC_ASSERT(*b.misalignment == *t.misalignment);
  RC_ASSERT(b.status == t.status);
  RC_ASSERT(b.message == t.message);
  RC_ASSERT(b.iterations == t.iterations);
  RC_ASSERT(b.chi2 == t.chi2);
  RC_ASSERT(b.dof == t.dof);
  RC_ASSERT(b.warnings == t.warnings);
}

RC_GTEST_PROP(PropertyImuModelJson, ReadingWhatTriadToJsonWroteGivesBackEveryField, ()) {
  TriadModel g = RandomTriad(7.29e-5, 0.01), a = RandomTriad(9.8, 0.01);
  a.second_order = UniformVec(-1e-4, 1e-4);
  g.g_sensitivity = Misalignment(1e-6);
  for (TriadModel* t : {&g, &a}) {
    t->white_noise_density = UniformVec(0, 1e-3);
    t->bias_instability = UniformVec(0, 1e-4);
    t->random_walk = UniformVec(0, 1e-5);
    t->quantization_counts = Vector3d::Constant(*rc::gen::element(0.0, 1.0));
  }
  const std::string text = "{\"name\": \"prop\", \"gyro\": " + TriadToJson(g) + ", \"accel\": " + TriadToJson(a, 0) + "}";
  const ImuModel m = ImuModelFromJsonText(text, "prop.json");
  RC_ASSERT(m.name == std::string("prop"));
  for (const auto& [in, out] : {std::pair{&g, &m.gyro}, std::pair{&a, &m.accel}}) {
    RC_ASSERT(out->scale_factor == in->scale_factor);
    RC_ASSERT(out->bias == in->bias);
    RC_ASSERT(out->misalignment == in->misalignment);
    RC_ASSERT(out->second_order == in->second_order);
    RC_ASSERT(out->g_sensitivity == in->g_sensitivity);
    RC_ASSERT(out->white_noise_density == in->white_noise_density);
    RC_ASSERT(out->bias_instability == in->bias_instability);
    RC_ASSERT(out->random_walk == in->random_walk);
    RC_ASSERT(out->quantization_counts == in->quantization_counts);
  }
}

RC_GTEST_PROP(PropertySimulate, ReadImuCsvGivesBackEverySampleTheSimulatorProduced, ()) {
  const std::string dir = test::TempDir("prop_sim");
  ImuPreset imu = MakeImuPreset(*rc::gen::element<std::string>("paper-fog", "nav-fog", "tactical-fog", "mems"),
                                *rc::gen::inRange(1, 1000));
  const Procedure proc = ProcedurePreset(*rc::gen::element<std::string>("classic6", "best6"), 43.88);
  SimulationOptions o;
  o.seed = *rc::gen::inRange(1, 1 << 30);
  o.dwell_s = Uniform(0.5, 2.0);
  o.rate_hz = *rc::gen::element(10.0, 25.0, 100.0);
  o.temperature = *rc::gen::arbitrary<bool>();
  // The same seed streams the same samples to a sink and to imu.csv.
  std::vector<double> t;
  std::vector<Vector3d> gy, ac;
  Simulate(imu, proc, Site::At(43.88, 220), o,
           [&](double ts, const Vector3d& g, const Vector3d& a, double) {
             t.push_back(ts);
             gy.push_back(g);
             ac.push_back(a);
           },
           nullptr);
  SimulateToDirectory(imu, proc, Site::At(43.88, 220), o, dir);
  const Recording rec = ReadImuCsv(dir + "/imu.csv");
  RC_ASSERT(rec.size() == t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    RC_ASSERT(std::abs(rec.t[i] - t[i]) <= 5e-7);
    // Written with 4 decimals (or as integers when quantized to whole counts).
    RC_ASSERT((rec.gyro[i] - gy[i]).cwiseAbs().maxCoeff() <= 5.01e-5);
    RC_ASSERT((rec.accel[i] - ac[i]).cwiseAbs().maxCoeff() <= 5.01e-5);
  }
  std::filesystem::remove_all(dir);
}

RC_GTEST_PROP(PropertySession, LoadSessionReadsBackWhatSaveSessionWrote, ()) {
  const std::string dir = test::TempDir("prop_session");
  Session s;
  if (*rc::gen::arbitrary<bool>()) s.site = Site::At(Uniform(-89, 89), Uniform(-100, 5000));
  if (*rc::gen::arbitrary<bool>()) s.sample_rate_hz = LogUniform(1, 1e5);
  s.imu_name = *rc::gen::element<std::string>("paper-fog", "a \"quoted\" imu", "ü");
  s.procedure = "prop";
  if (*rc::gen::arbitrary<bool>()) s.nominal = ImuModel{s.imu_name, RandomTriad(7.29e-5, 0.0), RandomTriad(9.8, 0.01)};
  s.gyro_unit = *rc::gen::element(ValueUnit::kCounts, ValueUnit::kDegPerS, ValueUnit::kRadPerS);
  s.accel_unit = *rc::gen::element(ValueUnit::kCounts, ValueUnit::kMPerS2, ValueUnit::kMilliG);
  const int n = *rc::gen::inRange(0, 30);
  double t0 = 0;
  std::size_t i0 = 0;
  const std::vector<std::string> letters = {"ENU", "ESD", "NUE", "SDE", "UEN", "DES", "UNW", "NWU"};
  for (int k = 0; k < n; ++k) {
    SessionPosition p;
    p.label = "p" + std::to_string(k);
    const int kind = *rc::gen::inRange(0, 3);  // letters, quaternion, none
    if (kind == 0) {
      p.orientation = *rc::gen::elementOf(letters);
      p.c_b_n = OrientationFromLetters(p.orientation);
    } else if (kind == 1) {
      p.c_b_n = SmallRotation(UniformVec(-0.5, 0.5)) * OrientationFromLetters(*rc::gen::elementOf(letters));
    }
    if (*rc::gen::arbitrary<bool>()) {
      p.start_s = t0 + Uniform(0, 10);
      p.end_s = p.start_s + Uniform(0.1, 500);
      t0 = p.end_s;
    } else {
      p.start_sample = i0 + *rc::gen::inRange(0, 100);
      p.end_sample = *p.start_sample + *rc::gen::inRange(1, 10000);
      i0 = *p.end_sample;
    }
    s.positions.push_back(p);
  }
  const int m = *rc::gen::inRange(0, 5);
  for (int k = 0; k < m; ++k) {
    SessionRotation r;
    r.label = "r" + std::to_string(k);
    r.frame = *rc::gen::element<std::string>("nav", "body");
    r.axis = UniformVec(0.1, 1).normalized();
    if (*rc::gen::arbitrary<bool>()) r.rate_radps = Uniform(-1, 1) + 2;
    else r.angle_rad = Uniform(-3, 3);
    r.start_s = Uniform(0, 100);
    r.end_s = r.start_s + Uniform(0.1, 10);
    s.rotations.push_back(r);
  }
  SaveSession(s, dir + "/session.json");
  const Session b = LoadSession(dir);
  RC_ASSERT(b.site.has_value() == s.site.has_value());
  if (s.site) {
    RC_ASSERT(b.site->latitude_deg == s.site->latitude_deg);
    RC_ASSERT(b.site->height_m == s.site->height_m);
    RC_ASSERT(b.site->gravity_mps2 == s.site->gravity_mps2);
  }
  RC_ASSERT(b.sample_rate_hz == s.sample_rate_hz);
  RC_ASSERT(b.imu_name == s.imu_name);
  RC_ASSERT(b.gyro_unit == s.gyro_unit);
  RC_ASSERT(b.accel_unit == s.accel_unit);
  RC_ASSERT(b.nominal.has_value() == s.nominal.has_value());
  if (s.nominal) {
    RC_ASSERT(b.nominal->accel.scale_factor == s.nominal->accel.scale_factor);
    RC_ASSERT(b.nominal->accel.misalignment == s.nominal->accel.misalignment);
    RC_ASSERT(b.nominal->gyro.bias == s.nominal->gyro.bias);
  }
  RC_ASSERT(b.positions.size() == s.positions.size());
  for (std::size_t k = 0; k < s.positions.size(); ++k) {
    const SessionPosition &x = b.positions[k], &y = s.positions[k];
    RC_ASSERT(x.label == y.label);
    RC_ASSERT(x.orientation == y.orientation);
    RC_ASSERT(x.start_sample == y.start_sample);
    RC_ASSERT(x.end_sample == y.end_sample);
    if (!y.start_sample) {
      RC_ASSERT(x.start_s == y.start_s);
      RC_ASSERT(x.end_s == y.end_s);
    }
    RC_ASSERT(x.c_b_n.has_value() == y.c_b_n.has_value());
    if (y.c_b_n) RC_ASSERT((*x.c_b_n - *y.c_b_n).cwiseAbs().maxCoeff() <= 1e-12);
  }
  RC_ASSERT(b.rotations.size() == s.rotations.size());
  for (std::size_t k = 0; k < s.rotations.size(); ++k) {
    const SessionRotation &x = b.rotations[k], &y = s.rotations[k];
    RC_ASSERT(x.frame == y.frame);
    RC_ASSERT((x.axis - y.axis).norm() <= 1e-12);
    RC_ASSERT(x.rate_radps == y.rate_radps);
    RC_ASSERT(x.angle_rad.has_value() == y.angle_rad.has_value());
    if (y.angle_rad) RC_ASSERT(std::abs(*x.angle_rad - *y.angle_rad) <= 1e-12);
  }
  std::filesystem::remove_all(dir);
}
