// Thermal terms (thermal.hpp): simulated soak sessions of one unit against the
// simulator's truth coefficients, the held-out check, the design check, bad input.
#include "strapcal/thermal.hpp"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "strapcal/batch.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/report.hpp"
#include "strapcal/settings.hpp"
#include "strapcal/error.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/simulator.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

constexpr double kLatitude = 43.88;

// One soak session of unit `unit_seed` (nav-fog) at `temp_c`, noise from `seed`: its directory.
std::string SoakSession(const std::string& dir, std::uint64_t unit_seed, std::uint64_t seed, double temp_c,
                        SimulationTruth* truth = nullptr) {
  const ImuPreset imu = MakeImuPreset("nav-fog", unit_seed);
  SimulationOptions o;
  o.seed = seed;
  o.dwell_s = 120;
  o.rate_hz = 50;
  o.temperature_profile = TemperatureProfile::kSoak;
  o.temperature_c = temp_c;
  SimulateToDirectory(imu, ResolveProcedure("best6", kLatitude), Site::At(kLatitude, 220), o, dir, truth);
  return dir;
}

CalibrateOptions NormLm() {
  CalibrateOptions o;
  o.method = Method::kNormLM;
  return o;
}

const std::vector<double> kSoaks = {-20, 0, 20, 40, 60};

struct SoakFit {
  ThermalResult fit;
  SimulationTruth truth;
};

// Five soak sessions of one unit, fitted with order 2 for both terms at the truth's reference.
SoakFit FitSoaks(std::uint64_t unit_seed, const std::string& name) {
  const std::string root = test::TempDir(name);
  std::vector<std::string> dirs;
  SimulationTruth truth;
  for (std::size_t i = 0; i < kSoaks.size(); ++i)
    dirs.push_back(SoakSession(root + "/s" + std::to_string(i), unit_seed, 100 * unit_seed + i, kSoaks[i], &truth));
  ThermalOptions t;
  t.bias_order = 2;
  t.scale_factor_order = 2;
  t.reference_c = truth.gyro_thermal.reference_c;
  return {CalibrateThermal(dirs, NormLm(), t), truth};
}

// The truth coefficients c0, c1, c2 of one axis at the truth's reference.
Eigen::Vector3d TruthBias(const TriadModel& m, const TriadThermalTruth& th, int i) {
  return {m.bias(i), th.bias_per_c(i), th.bias_per_c2(i)};
}
Eigen::Vector3d TruthScale(const TriadModel& m, const TriadThermalTruth& th, int i) {
  const double k = m.scale_factor(i);
  return {k, 1e-6 * k * th.scale_factor_ppm_per_c(i), 1e-6 * k * th.scale_factor_ppm_per_c2(i)};
}

const std::vector<std::uint64_t> kUnits = {3, 11, 29};

TEST(Thermal, RecoversTheCoefficientsOfSimulatedSoakSessionsWithinTheirSigma) {
  const double bound = test::SigmaBound(static_cast<int>(kUnits.size()) * 2 * 3 * 6);
  for (std::uint64_t unit : kUnits) {
    const SoakFit s = FitSoaks(unit, "thermal_soak_" + std::to_string(unit));
    ASSERT_TRUE(s.fit.converged()) << s.fit.message;
    ASSERT_TRUE(s.fit.model.gyro && s.fit.model.accel);
    for (const TriadThermal* th : {&*s.fit.model.gyro, &*s.fit.model.accel}) {
      const TriadModel& m = s.truth.imu.triad(th->sensor);
      const TriadThermalTruth& tt = th->sensor == Sensor::kGyro ? s.truth.gyro_thermal : s.truth.accel_thermal;
      for (int i = 0; i < 3; ++i) {
        const ThermalAxis& a = th->axes[static_cast<std::size_t>(i)];
        const Eigen::Vector3d tb = TruthBias(m, tt, i), tk = TruthScale(m, tt, i);
        for (int k = 0; k < 3; ++k) {
          const double zb = (a.bias.coefficients(k) - tb(k)) / a.bias.Sd()(k);
          const double zk = (a.scale_factor.coefficients(k) - tk(k)) / a.scale_factor.Sd()(k);
          EXPECT_LT(std::abs(zb), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " b" << k
                                         << " " << a.bias.coefficients(k) << " truth " << tb(k);
          EXPECT_LT(std::abs(zk), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " k" << k
                                         << " " << a.scale_factor.coefficients(k) << " truth " << tk(k);
          // The figures for the note: z of every coefficient.
          std::printf("thermal z unit %llu %s %d b%d %+.2f k%d %+.2f\n", static_cast<unsigned long long>(unit),
                      ToString(th->sensor), i, k, zb, k, zk);
        }
      }
    }
  }
}

// A session calibrated alone at `temp_c` (`held`) against the model's prediction
// there: each bias and scale-factor z within `bound`. Returns the largest |z| of
// `held` against `without`, a calibration without thermal terms, for the check
// that leaving them out fails.
double HeldOutZ(const ThermalModel& model, const CalibrationResult& held, const CalibrationResult& without,
                double temp_c, double bound, std::uint64_t unit, const char* what) {
  double worst_without = 0;
  const double d = temp_c - model.reference_c;
  for (const TriadThermal* th : {&*model.gyro, &*model.accel}) {
    const TriadCalibration& h = th->sensor == Sensor::kGyro ? *held.gyro : *held.accel;
    const TriadCalibration& w = th->sensor == Sensor::kGyro ? *without.gyro : *without.accel;
    for (int i = 0; i < 3; ++i) {
      const ThermalAxis& a = th->axes[static_cast<std::size_t>(i)];
      const double zb = (h.bias(i) - a.bias.Value(d)) / std::hypot(h.bias_sd(i), a.bias.ValueSd(d));
      const double zk = (h.scale_factor(i) - a.scale_factor.Value(d)) / std::hypot(h.scale_factor_sd(i), a.scale_factor.ValueSd(d));
      EXPECT_LT(std::abs(zb), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " bias";
      EXPECT_LT(std::abs(zk), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " scale factor";
      const double wb = (h.bias(i) - w.bias(i)) / std::hypot(h.bias_sd(i), w.bias_sd(i));
      const double wk = (h.scale_factor(i) - w.scale_factor(i)) / std::hypot(h.scale_factor_sd(i), w.scale_factor_sd(i));
      worst_without = std::max({worst_without, std::abs(wb), std::abs(wk)});
      std::printf("%s unit %llu %s %d: with terms z bias %+.2f sf %+.2f; without z bias %+.1f sf %+.1f\n", what,
                  static_cast<unsigned long long>(unit), ToString(th->sensor), i, zb, zk, wb, wk);
    }
  }
  return worst_without;
}

TEST(Thermal, PredictsAHeldOutSessionWithinItsSigmaAndAOneTemperatureCalibrationDoesNot) {
  // Each unit: the fit's prediction at 30 deg C against a session calibrated there; the
  // calibration at 20 deg C alone (no thermal terms) against the same session.
  const int checks = static_cast<int>(kUnits.size()) * 2 * 3 * 2;
  const double bound = test::SigmaBound(checks);
  double worst_without = 0;
  for (std::uint64_t unit : kUnits) {
    const SoakFit s = FitSoaks(unit, "thermal_held_" + std::to_string(unit));
    ASSERT_TRUE(s.fit.converged()) << s.fit.message;
    const std::string dir = SoakSession(test::TempDir("thermal_held_out_" + std::to_string(unit)), unit,
                                        100 * unit + 77, 30.0);
    const CalibrationResult held = CalibrateSession(dir, NormLm());
    ASSERT_EQ(held.status, CalibrationStatus::kConverged) << held.message;
    const CalibrationResult& at20 = s.fit.sessions[2].calibration;  // the 20 deg C soak
    ASSERT_NEAR(s.fit.sessions[2].temperature_c, 20.0, 0.01);
    worst_without = std::max(worst_without, HeldOutZ(s.fit.model, held, at20, 30.0, bound, unit, "thermal held-out"));
  }
  // Without the thermal terms the same check fails: 10 deg C away the one-temperature
  // calibration is many sigma off (quartz accelerometers: ~100 ppm per deg C).
  EXPECT_GT(worst_without, bound);
}

TEST(Thermal, TheDesignCheckRefusesOneTemperatureForAnOrderOneFitNamingTheTerm) {
  ThermalOptions o;
  EXPECT_EQ(ThermalDesignProblem({20, 20.2, 19.9}, {0, 0, 0}, 0, false, o, "accel x bias"), "");
  const std::string one = ThermalDesignProblem({20, 20.2, 19.9}, {0, 0, 0}, 1, false, o, "accel x bias");
  EXPECT_NE(one.find("the accel x bias of order 1 needs sessions at 2 temperatures"), std::string::npos) << one;
  const std::string close = ThermalDesignProblem({20, 23}, {0, 0}, 1, false, o, "gyro y scale factor");
  EXPECT_NE(close.find("gyro y scale factor of order 1 needs temperatures spanning 5 deg C"), std::string::npos) << close;
  const std::string two = ThermalDesignProblem({0, 20, 40}, {0, 0, 0}, 2, false, o, "gyro z bias");
  EXPECT_EQ(two, "");
  EXPECT_NE(ThermalDesignProblem({0, 40}, {0, 0}, 2, false, o, "gyro z bias").find("needs sessions at 3 temperatures"),
            std::string::npos);
  const std::string rate = ThermalDesignProblem({0, 20, 40}, {0, 0, 0}, 1, true, o, "gyro x bias");
  EXPECT_NE(rate.find("dT/dt term needs sessions whose temperature rates differ"), std::string::npos) << rate;
}

TEST(Thermal, FitsAKnownPolynomialExactlyAndItsSigmaFromTheWeights) {
  // Noise-free values of 5 + 0.2 dT - 0.003 dT^2 (counts) at 5 temperatures, sigma 0.1 counts.
  const std::vector<double> t = {-20, 0, 20, 40, 60}, r(5, 0.0), sd(5, 0.1);
  std::vector<double> v;
  for (double x : t) v.push_back(5 + 0.2 * (x - 20) - 0.003 * (x - 20) * (x - 20));
  const ThermalPolynomial p = FitThermalPolynomial(t, r, v, sd, 20, 2, false);
  EXPECT_NEAR(p.coefficients(0), 5, 1e-10);
  EXPECT_NEAR(p.coefficients(1), 0.2, 1e-12);
  EXPECT_NEAR(p.coefficients(2), -0.003, 1e-13);
  EXPECT_NEAR(p.chi2, 0, 1e-12);
  EXPECT_EQ(p.dof, 2);
  // The slope of a straight line through equally weighted points: sigma / sqrt(sum dT^2).
  const ThermalPolynomial l = FitThermalPolynomial(t, r, v, sd, 20, 1, false);
  EXPECT_NEAR(l.Sd()(1), 0.1 / std::sqrt(4000.0), 1e-12);
  // ppm of a scale factor: c1 / c0 * 1e6.
  EXPECT_NEAR(p.Ppm(1), 0.2 / 5 * 1e6, 1e-6);
}

TEST(Thermal, TheOrderIsChosenBySignificance) {
  // A straight bias line (order 1 lowers chi2 hugely, order 2 not at all) and a curved scale factor.
  ThermalOptions o;
  const std::vector<double> t = {-20, 0, 20, 40, 60};
  std::vector<ThermalSession> sessions;
  test::Normal normal(5);
  for (double x : t) {
    ThermalSession s;
    s.source = "s" + std::to_string(static_cast<int>(x));
    s.temperature_c = x;
    TriadCalibration c;
    c.sensor = Sensor::kAccel;
    for (int i = 0; i < 3; ++i) {
      c.bias(i) = 10 + 0.5 * (x - 20);  // noise-free: order 2 lowers chi2 by nothing
      c.scale_factor(i) = 1900 * (1 + 1e-4 * (x - 20) + 1e-6 * (x - 20) * (x - 20)) + 0.001 * normal();
    }
    c.bias_sd.setConstant(0.01);
    c.scale_factor_sd.setConstant(0.001);
    c.status = CalibrationStatus::kConverged;
    s.calibration.accel = c;
    s.calibration.status = CalibrationStatus::kConverged;
    s.calibration.message.clear();
    sessions.push_back(s);
  }
  const ThermalResult r2 = FitThermal(sessions, o);
  ASSERT_TRUE(r2.converged()) << r2.message;
  for (const auto& a : r2.model.accel->axes) {
    EXPECT_EQ(a.bias.order, 1) << a.bias.choice;
    EXPECT_EQ(a.scale_factor.order, 2) << a.scale_factor.choice;
  }
  EXPECT_FALSE(r2.model.gyro);
  // One session: refused.
  const ThermalResult one = FitThermal({sessions[0]}, o);
  EXPECT_EQ(one.status, CalibrationStatus::kRefusedWeakDesign);
  // Order 1 asked at one temperature (all sessions at 20 deg C): refused, naming the term.
  for (auto& s : sessions) s.temperature_c = 20;
  o.bias_order = 1;
  const ThermalResult flat = FitThermal(sessions, o);
  EXPECT_EQ(flat.status, CalibrationStatus::kRefusedWeakDesign);
  EXPECT_NE(flat.message.find("accel x bias of order 1"), std::string::npos) << flat.message;
}

TEST(Thermal, TheCalibrationFileRoundTripsAndApplyCorrectsToTheReference) {
  ThermalResult r;
  r.status = CalibrationStatus::kConverged;
  r.model.reference_c = 25;
  r.model.min_c = -20;
  r.model.max_c = 60;
  TriadThermal th;
  th.sensor = Sensor::kAccel;
  for (auto& a : th.axes) {
    a.bias = FitThermalPolynomial({0, 25, 50}, {0, 0, 0}, {-40, 10, 60}, {1, 1, 1}, 25, 1, false);
    a.scale_factor = FitThermalPolynomial({0, 25, 50}, {0, 0, 0}, {1900 * 0.99, 1900, 1900 * 1.01}, {1, 1, 1}, 25, 1, false);
  }
  r.model.accel = th;
  TriadCalibration c;
  c.sensor = Sensor::kAccel;
  c.scale_factor.setConstant(1900);
  c.bias.setConstant(10);
  c.status = CalibrationStatus::kConverged;
  r.reference.accel = c;
  r.reference.status = CalibrationStatus::kConverged;
  const std::string text = ToJson(r);
  const std::optional<ThermalModel> m = ThermalModelFromJsonText(text, "mem.json");
  ASSERT_TRUE(m);
  EXPECT_EQ(m->reference_c, 25);
  EXPECT_EQ(m->max_c, 60);
  ASSERT_TRUE(m->accel);
  EXPECT_NEAR(m->accel->axes[1].bias.coefficients(1), 2.0, 1e-12);  // 100 counts over 50 deg C
  // At 50 deg C an input x reads 1900*1.01 x + 60; corrected it reads as at 25 deg C: 1900 x + 10.
  ThermalCorrector corr(*m);
  Eigen::Vector3d ya = Eigen::Vector3d::Constant(1900 * 1.01 * 9.8 + 60);
  corr.Correct(0, 50, nullptr, &ya);
  EXPECT_NEAR(ya(0), 1900 * 9.8 + 10, 1e-9);
  EXPECT_EQ(corr.RangeProblem(64), "");
  EXPECT_NE(corr.RangeProblem(66).find("outside the calibrated range -20.00 to 60.00 deg C by more than the margin 5"),
            std::string::npos);
  EXPECT_EQ(ThermalCorrector(*m, 10.0).RangeProblem(66), "");
  EXPECT_FALSE(ThermalModelFromJsonText(ToJson(r.reference), "plain.json"));
}

TEST(Thermal, ATemperatureColumnWithAGapOrNaNIsAnErrorAtItsLineAndColumn) {
  const std::string dir = test::TempDir("thermal_column");
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir + "/" + name) << text;
    return dir + "/" + name;
  };
  const ReaderOptions ro = ImuCsvReaderOptions();
  const std::string good = write("good.csv", "t,gx,gy,gz,ax,ay,az,temp_c\n0,1,2,3,4,5,6,20.5\n1,1,2,3,4,5,6,21.5\n");
  const TemperatureSeries s = ReadTemperatureColumn(good, ro);
  ASSERT_EQ(s.temp_c.size(), 2u);
  ThermalSession ts;
  MeasureTemperature(s, &ts);
  EXPECT_DOUBLE_EQ(ts.temperature_c, 21.0);
  EXPECT_DOUBLE_EQ(ts.rate_c_per_s, 1.0);
  auto message = [&](const std::string& file) {
    try {
      ReadTemperatureColumn(file, ro);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(write("nan.csv", "t,gx,gy,gz,ax,ay,az,temp_c\n0,1,2,3,4,5,6,20.5\n1,1,2,3,4,5,6,nan\n")),
            dir + "/nan.csv:3:15: column 8 \"temp_c\" (temperature, deg C): expected a finite number, found \"nan\"");
  const std::string gap = message(write("gap.csv", "t,gx,gy,gz,ax,ay,az,temp_c\n0,1,2,3,4,5,6,20.5\n1,1,2,3,4,5,6,\n"));
  EXPECT_EQ(gap.rfind(dir + "/gap.csv:3:", 0), 0u) << gap;
  const std::string none = message(write("none.csv", "t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n"));
  EXPECT_NE(none.find("no temperature column \"temp_c\" (deg C) in the header"), std::string::npos) << none;
  const std::string kelvin = message(write("k.csv", "t,gx,gy,gz,ax,ay,az,temp_c\n0,1,2,3,4,5,6,293.15\n"));
  EXPECT_NE(kelvin.find("outside -100 to 200 deg C"), std::string::npos) << kelvin;
}

TEST(Thermal, ASoakProfileHoldsItsTemperatureAndTheTruthCarriesTheCoefficients) {
  const std::string dir = test::TempDir("thermal_sim");
  SimulationTruth truth;
  SoakSession(dir, 5, 6, -10.0, &truth);
  const TemperatureSeries s = ReadTemperatureColumn(dir + "/imu.csv", ImuCsvReaderOptions());
  ThermalSession ts;
  MeasureTemperature(s, &ts);
  // The column is the temperature with 0.01 deg C noise: its mean within 5 sigma of the mean.
  EXPECT_NEAR(ts.temperature_c, -10.0, 5 * 0.01 / std::sqrt(static_cast<double>(s.temp_c.size())) + 1e-3);
  EXPECT_NEAR(ts.temperature_sd_c, 0.01, 0.002);
  std::stringstream j;
  j << std::ifstream(dir + "/truth.json").rdbuf();
  EXPECT_NE(j.str().find("\"scale_factor_ppm_per_c\""), std::string::npos);
  EXPECT_NE(j.str().find("\"profile\": \"soak\""), std::string::npos);
  EXPECT_TRUE(truth.gyro_thermal.any());
  EXPECT_TRUE(truth.accel_thermal.any());
}

TEST(Thermal, ARampProfileRisesAtItsRateInTheTemperatureColumn) {
  const std::string dir = test::TempDir("thermal_ramp");
  SimulationOptions o;
  o.seed = 4;
  o.dwell_s = 60;
  o.rate_hz = 20;
  o.temperature_profile = TemperatureProfile::kRamp;
  o.temperature_c = 10;
  o.ramp_c_per_min = 1.0;
  SimulationTruth truth;
  SimulateToDirectory(MakeImuPreset("nav-fog", 4), ResolveProcedure("best6", kLatitude), Site::At(kLatitude, 220), o,
                      dir, &truth);
  const TemperatureSeries s = ReadTemperatureColumn(dir + "/imu.csv", ImuCsvReaderOptions());
  ThermalSession ts;
  MeasureTemperature(s, &ts);
  // The slope's sigma: each reading's 0.01 deg C noise and its 0.001 deg C text step, over n samples spanning D s.
  const double n = static_cast<double>(s.t_s.size()), span = s.t_s.back() - s.t_s.front();
  const double sd_reading = std::sqrt(0.01 * 0.01 + 0.001 * 0.001 / 12);
  const double sd_slope = sd_reading * std::sqrt(12.0 / (n * span * span));
  EXPECT_LT(std::abs(ts.rate_c_per_s - 1.0 / 60), test::SigmaBound(1) * sd_slope) << ts.rate_c_per_s;
  EXPECT_DOUBLE_EQ(truth.temperature_min_c, 10.0);
  EXPECT_NEAR(truth.temperature_max_c, 10.0 + s.t_s.back() / 60, 1.0 / 60 / o.rate_hz);
  EXPECT_EQ(truth.temperature_profile, TemperatureProfile::kRamp);
}

// ---- one session on a temperature cycle (CalibrateThermalRamp)

// best6 repeated `passes` times: one recording whose rests come back to each attitude once a pass.
Procedure RepeatedBest6(int passes) {
  const Procedure one = ResolveProcedure("best6", kLatitude);
  Procedure p;
  p.name = "best6x" + std::to_string(passes);
  for (int k = 0; k < passes; ++k) p.steps.insert(p.steps.end(), one.steps.begin(), one.steps.end());
  return p;
}

// One session of unit `unit_seed` (nav-fog) on a cycle from -20 deg C up to about 60 and back:
// 8 passes of best6 (60 s rests at 25 Hz), 4 rising and 4 falling.
std::string CycleSession(const std::string& dir, std::uint64_t unit_seed, std::uint64_t seed, SimulationTruth* truth) {
  SimulationOptions o;
  o.seed = seed;
  o.dwell_s = 60;
  o.rate_hz = 25;
  o.temperature_profile = TemperatureProfile::kCycle;
  o.temperature_c = -20;
  o.ramp_c_per_min = 2.5;
  SimulateToDirectory(MakeImuPreset("nav-fog", unit_seed), RepeatedBest6(8), Site::At(kLatitude, 220), o, dir, truth);
  return dir;
}

struct CycleFit {
  ThermalResult fit;
  SimulationTruth truth;
  std::string dir;
};

CycleFit FitCycle(std::uint64_t unit_seed, const std::string& name, bool rate_term) {
  CycleFit c;
  c.dir = CycleSession(test::TempDir(name), unit_seed, 7 * unit_seed + 1, &c.truth);
  ThermalOptions t;
  t.bias_order = 2;
  t.scale_factor_order = 2;
  t.gyro_rate_term = rate_term;
  t.reference_c = c.truth.gyro_thermal.reference_c;
  c.fit = CalibrateThermal({c.dir}, NormLm(), t);
  return c;
}

const std::vector<std::uint64_t> kCycleUnits = {3, 11};

// What b0 of a fit across one session's rests can recover: the turn-on bias plus the mean
// drift over the session's dwells (truth's session_bias) less the mean thermal bias there,
// computed from the truth's terms at each dwell sample's temperature and rate (counts).
Eigen::Vector3d RecoverableB0(const CycleFit& c, Sensor sensor) {
  const TriadThermalTruth& th = sensor == Sensor::kGyro ? c.truth.gyro_thermal : c.truth.accel_thermal;
  const Session session = LoadSession(c.dir);
  const TemperatureSeries ts = ReadTemperatureColumn(c.dir + "/imu.csv", ImuCsvReaderOptions());
  const double t_end = ts.t_s.back() + (ts.t_s[1] - ts.t_s[0]), rate = 2.5 / 60;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  long n = 0;
  for (const auto& p : session.positions)
    for (std::size_t i = 0; i < ts.t_s.size(); ++i) {
      if (ts.t_s[i] < p.start_s || ts.t_s[i] >= p.end_s) continue;
      const double d = ts.temp_c[i] - th.reference_c, r = ts.t_s[i] > 0.5 * t_end ? -rate : rate;
      sum += th.bias_per_c * d + th.bias_per_c2 * d * d + th.bias_per_c_per_s * r;
      ++n;
    }
  const Eigen::Vector3d& session_bias = sensor == Sensor::kGyro ? c.truth.gyro_session_bias : c.truth.accel_session_bias;
  return session_bias - sum / static_cast<double>(n);
}

TEST(Thermal, RecoversTheCoefficientsAndTheGyroRateTermFromOneSessionOnATemperatureCycle) {
  // Per unit: 2 triads x 3 axes x (b0, b1, b2, k0, k1, k2), and the 3 gyro dT/dt terms.
  const double bound = test::SigmaBound(static_cast<int>(kCycleUnits.size()) * (36 + 3));
  for (std::uint64_t unit : kCycleUnits) {
    const CycleFit c = FitCycle(unit, "thermal_cycle_" + std::to_string(unit), true);
    ASSERT_TRUE(c.fit.converged()) << c.fit.message;
    ASSERT_TRUE(c.fit.model.gyro && c.fit.model.accel);
    EXPECT_EQ(c.fit.sessions.size(), 8u);
    std::printf("thermal cycle unit %llu: %.1f to %.1f deg C, groups %.1f to %.1f deg C\n",
                static_cast<unsigned long long>(unit), c.truth.temperature_min_c, c.truth.temperature_max_c,
                c.fit.model.min_c, c.fit.model.max_c);
    for (const TriadThermal* th : {&*c.fit.model.gyro, &*c.fit.model.accel}) {
      const TriadModel& m = c.truth.imu.triad(th->sensor);
      const TriadThermalTruth& tt = th->sensor == Sensor::kGyro ? c.truth.gyro_thermal : c.truth.accel_thermal;
      const Eigen::Vector3d b0 = RecoverableB0(c, th->sensor);
      for (int i = 0; i < 3; ++i) {
        const ThermalAxis& a = th->axes[static_cast<std::size_t>(i)];
        Eigen::Vector3d tb = TruthBias(m, tt, i);
        tb(0) = b0(i);  // one session: its drift is common to every group
        const Eigen::Vector3d tk = TruthScale(m, tt, i);
        for (int k = 0; k < 3; ++k) {
          const double zb = (a.bias.coefficients(k) - tb(k)) / a.bias.Sd()(k);
          const double zk = (a.scale_factor.coefficients(k) - tk(k)) / a.scale_factor.Sd()(k);
          EXPECT_LT(std::abs(zb), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " b" << k;
          EXPECT_LT(std::abs(zk), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " k" << k;
          std::printf("thermal cycle z unit %llu %s %d b%d %+.2f k%d %+.2f\n", static_cast<unsigned long long>(unit),
                      ToString(th->sensor), i, k, zb, k, zk);
        }
        if (th->sensor == Sensor::kGyro) {
          ASSERT_TRUE(a.bias.rate_term);
          const double r = a.bias.coefficients(3), zr = (r - tt.bias_per_c_per_s(i)) / a.bias.Sd()(3);
          EXPECT_LT(std::abs(zr), bound) << "unit " << unit << " gyro axis " << i << " dT/dt " << r << " truth "
                                         << tt.bias_per_c_per_s(i);
          std::printf("thermal cycle z unit %llu gyro %d r %+.2f (%.4g +- %.3g, truth %.4g counts/(degC/s))\n",
                      static_cast<unsigned long long>(unit), i, zr, r, a.bias.Sd()(3), tt.bias_per_c_per_s(i));
        }
      }
    }
  }
}

TEST(Thermal, ACycleCalibrationPredictsAHeldOutSoakAndTheSameSessionWithoutThermalTermsDoesNot) {
  // The fit from one cycle session against a soak session at 40 deg C calibrated alone; the
  // same cycle session calibrated as one (no thermal terms) against the same soak.
  const double bound = test::SigmaBound(static_cast<int>(kCycleUnits.size()) * 2 * 3 * 2);
  double worst_without = 0;
  for (std::uint64_t unit : kCycleUnits) {
    const CycleFit c = FitCycle(unit, "thermal_cycle_held_" + std::to_string(unit), false);
    ASSERT_TRUE(c.fit.converged()) << c.fit.message;
    ASSERT_LT(c.fit.model.min_c, 40.0);
    ASSERT_GT(c.fit.model.max_c, 40.0);
    const std::string dir = SoakSession(test::TempDir("thermal_cycle_soak_" + std::to_string(unit)), unit,
                                        100 * unit + 78, 40.0);
    const CalibrationResult held = CalibrateSession(dir, NormLm());
    ASSERT_EQ(held.status, CalibrationStatus::kConverged) << held.message;
    const CalibrationResult whole = CalibrateSession(c.dir, NormLm());
    ASSERT_EQ(whole.status, CalibrationStatus::kConverged) << whole.message;
    worst_without =
        std::max(worst_without, HeldOutZ(c.fit.model, held, whole, 40.0, bound, unit, "thermal cycle held-out"));
  }
  EXPECT_GT(worst_without, bound);
}

TEST(Thermal, TheDesignCheckRefusesARampTooSlowForTheOrder) {
  // 0.02 deg C per min: the 4 passes' temperatures lie within 1 deg C, one level for an order-1 fit.
  const std::string dir = test::TempDir("thermal_slow_ramp");
  SimulationOptions o;
  o.seed = 9;
  o.dwell_s = 20;
  o.rate_hz = 10;
  o.temperature_profile = TemperatureProfile::kRamp;
  o.temperature_c = 20;
  o.ramp_c_per_min = 0.02;
  SimulateToDirectory(MakeImuPreset("nav-fog", 9), RepeatedBest6(4), Site::At(kLatitude, 220), o, dir, nullptr);
  ThermalOptions t;
  t.bias_order = 1;
  const ThermalResult r = CalibrateThermal({dir}, NormLm(), t);
  EXPECT_EQ(r.status, CalibrationStatus::kRefusedWeakDesign);
  EXPECT_NE(r.message.find("bias of order 1 needs sessions at 2 temperatures at least 1 deg C apart; the 4 session(s) give 1"),
            std::string::npos) << r.message;
  // A constant ramp cannot see the gyro dT/dt term: every group has the same rate.
  ThermalOptions rate;
  rate.bias_order = 0;
  rate.scale_factor_order = 0;
  rate.gyro_rate_term = true;
  const ThermalResult rr = CalibrateThermal({dir}, NormLm(), rate);
  EXPECT_EQ(rr.status, CalibrationStatus::kRefusedWeakDesign);
  EXPECT_NE(rr.message.find("dT/dt term needs sessions whose temperature rates differ"), std::string::npos) << rr.message;
}

// ---- thermal terms in an IMU file, a batch unit, the report

std::string FileText(const std::string& f) {
  std::stringstream ss;
  ss << std::ifstream(f).rdbuf();
  return ss.str();
}

TEST(Thermal, AnImuFileCarriesThermalTermsIntoTheSimulator) {
  // truth.json of a soaked nav-fog unit read back as --imu: the same terms, and the same samples.
  const std::string dir = test::TempDir("thermal_imu_file");
  SoakSession(dir + "/preset", 5, 6, 40.0);
  const ImuPreset preset = MakeImuPreset("nav-fog", 5);
  const ImuPreset file = LoadImuPresetFile(dir + "/preset/truth.json");
  for (auto [a, b] : {std::pair{&file.gyro_thermal, &preset.gyro_thermal}, std::pair{&file.accel_thermal, &preset.accel_thermal}}) {
    EXPECT_EQ(a->reference_c, b->reference_c);
    EXPECT_EQ(a->bias_per_c, b->bias_per_c);
    EXPECT_EQ(a->bias_per_c2, b->bias_per_c2);
    EXPECT_EQ(a->scale_factor_ppm_per_c, b->scale_factor_ppm_per_c);
    EXPECT_EQ(a->scale_factor_ppm_per_c2, b->scale_factor_ppm_per_c2);
    EXPECT_EQ(a->bias_per_c_per_s, b->bias_per_c_per_s);
  }
  EXPECT_TRUE(file.accel_thermal.any());
  SimulationOptions o;
  o.seed = 6;
  o.dwell_s = 120;
  o.rate_hz = 50;
  o.temperature_profile = TemperatureProfile::kSoak;
  o.temperature_c = 40.0;
  SimulateToDirectory(file, ResolveProcedure("best6", kLatitude), Site::At(kLatitude, 220), o, dir + "/file", nullptr);
  EXPECT_EQ(FileText(dir + "/file/imu.csv"), FileText(dir + "/preset/imu.csv"));
  // Bad content is named with its field.
  auto message = [](const std::string& text) {
    try {
      TriadThermalTruth g, a;
      ImuThermalFromJsonText(text, "imu.json", &g, &a);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_EQ(message(R"({"accel": {"thermal": {"bias_counts_per_c_per_s": [1, 2, 3]}}})"),
            "imu.json: accel.thermal: unknown key \"bias_counts_per_c_per_s\"; expected reference_c, bias_counts_per_c, "
            "bias_counts_per_c2, scale_factor_ppm_per_c, scale_factor_ppm_per_c2 (the dT/dt term is the gyros')");
  EXPECT_EQ(message(R"({"gyro": {"thermal": {"bias_counts_per_c": [1, 2]}}})"),
            "imu.json: gyro.thermal.bias_counts_per_c: expected 3 numbers (x, y, z)");
}

// Three short soak sessions of one unit, for the batch and the report.
std::vector<std::string> ThreeSoaks(const std::string& root) {
  std::vector<std::string> dirs;
  const ImuPreset imu = MakeImuPreset("nav-fog", 4);
  for (int k = 0; k < 3; ++k) {
    SimulationOptions o;
    o.seed = 40 + static_cast<std::uint64_t>(k);
    o.dwell_s = 30;
    o.rate_hz = 20;
    o.temperature_profile = TemperatureProfile::kSoak;
    o.temperature_c = 20.0 * k;
    dirs.push_back(root + "/s" + std::to_string(k));
    SimulateToDirectory(imu, ResolveProcedure("best6", kLatitude), Site::At(kLatitude, 220), o, dirs.back(), nullptr);
  }
  return dirs;
}

TEST(Thermal, ABatchUnitWithThermalSettingsFitsItsSessionsAndWritesTheThermalFile) {
  const std::string dir = test::TempDir("thermal_batch");
  const std::vector<std::string> dirs = ThreeSoaks(dir);
  nlohmann::json unit = {{"serial", "T-1"}, {"input", dirs}, {"calibrate", {{"method", "norm-lm"}}},
                         {"thermal", {{"bias_order", 1}, {"scale_factor_order", "auto"}, {"margin_c", 3}}}};
  nlohmann::json manifest = {{"format", "strapcal-batch"}, {"version", 1}, {"units", nlohmann::json::array({unit})}};
  const Manifest m = ManifestFromJsonText(manifest.dump(), "manifest.json", dir);
  ASSERT_EQ(m.units.size(), 1u);
  ASSERT_TRUE(m.units[0].thermal);
  EXPECT_EQ(m.units[0].thermal->bias_order, 1);
  EXPECT_EQ(m.units[0].thermal->scale_factor_order, -1);
  const BatchUnitResult u = CalibrateUnit(m.units[0], true);
  ASSERT_EQ(u.verdict, UnitVerdict::kPass) << u.message;
  const std::optional<ThermalModel> model = ThermalModelFromJsonText(u.result_json, "T-1.json");
  ASSERT_TRUE(model);
  EXPECT_EQ(model->extrapolation_margin_c, 3.0);
  EXPECT_NEAR(model->min_c, 0.0, 0.01);
  EXPECT_NEAR(model->max_c, 40.0, 0.01);
  ASSERT_TRUE(model->accel);
  EXPECT_EQ(model->accel->axes[0].bias.order, 1);
  EXPECT_EQ(model->points.size(), 3u);
  // An unknown thermal key refuses the manifest, naming the unit and the key.
  unit["thermal"] = {{"order", 1}};
  manifest["units"] = nlohmann::json::array({unit});
  try {
    ManifestFromJsonText(manifest.dump(), "manifest.json", dir);
    ADD_FAILURE() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("units[0] (T-1).thermal: unknown thermal setting \"order\""), std::string::npos)
        << e.what();
  }
}

TEST(Thermal, TheReportChartsEachTermOverTheCalibratedRangeWithItsBandAndTheSessions) {
  const std::string dir = test::TempDir("thermal_report");
  ThermalOptions t;
  t.bias_order = 1;
  t.scale_factor_order = 1;
  const ThermalResult r = CalibrateThermal(ThreeSoaks(dir), NormLm(), t);
  ASSERT_TRUE(r.converged()) << r.message;
  const std::string text = ToJson(r);
  ReportInput in;
  in.results.push_back(CalibrationFromJson(text, "t.json"));
  in.thermal.push_back(ThermalModelFromJsonText(text, "t.json"));
  ReportStats st, plain_st;
  const std::string h = ReportHtml(in, {}, &st);
  EXPECT_NE(h.find("<h2>Temperature terms</h2>"), std::string::npos);
  for (const char* title : {"gyro bias less b0 against temperature", "gyro scale factor against temperature",
                            "accelerometer bias less b0 against temperature", "accelerometer scale factor against temperature"})
    EXPECT_NE(h.find(title), std::string::npos) << title;
  in.thermal.clear();
  ReportHtml(in, {}, &plain_st);
  EXPECT_EQ(st.charts, plain_st.charts + 4);  // 2 triads x (bias, scale factor)
}

}  // namespace
}  // namespace strapcal
