// Thermal terms (thermal.hpp): simulated soak sessions of one unit against the
// simulator's truth coefficients, the held-out check, the design check, bad input.
#include "strapcal/thermal.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "strapcal/calibrate.hpp"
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
    const double d = 30.0 - s.fit.model.reference_c;
    for (const TriadThermal* th : {&*s.fit.model.gyro, &*s.fit.model.accel}) {
      const TriadCalibration& h = th->sensor == Sensor::kGyro ? *held.gyro : *held.accel;
      const TriadCalibration& c20 = th->sensor == Sensor::kGyro ? *at20.gyro : *at20.accel;
      for (int i = 0; i < 3; ++i) {
        const ThermalAxis& a = th->axes[static_cast<std::size_t>(i)];
        const double zb = (h.bias(i) - a.bias.Value(d)) / std::hypot(h.bias_sd(i), a.bias.ValueSd(d));
        const double zk = (h.scale_factor(i) - a.scale_factor.Value(d)) / std::hypot(h.scale_factor_sd(i), a.scale_factor.ValueSd(d));
        EXPECT_LT(std::abs(zb), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " bias";
        EXPECT_LT(std::abs(zk), bound) << "unit " << unit << " " << ToString(th->sensor) << " axis " << i << " scale factor";
        const double wb = (h.bias(i) - c20.bias(i)) / std::hypot(h.bias_sd(i), c20.bias_sd(i));
        const double wk = (h.scale_factor(i) - c20.scale_factor(i)) / std::hypot(h.scale_factor_sd(i), c20.scale_factor_sd(i));
        worst_without = std::max({worst_without, std::abs(wb), std::abs(wk)});
        std::printf("thermal held-out unit %llu %s %d: with terms z bias %+.2f sf %+.2f; without z bias %+.1f sf %+.1f\n",
                    static_cast<unsigned long long>(unit), ToString(th->sensor), i, zb, zk, wb, wk);
      }
    }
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

}  // namespace
}  // namespace strapcal
