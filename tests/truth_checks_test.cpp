// Checks against hand-computed truth for code whose other tests could not see
// a wrong term (each was a surviving mutant of tests/mutants.json, docs/testing.md).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "strapcal/mean_covariance.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/thermal.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

// A straight ramp T = 20 + 0.05 t sampled at 10 Hz for 100 s: the session's
// rate is the slope 0.05 deg C/s, its mean the value at the middle time, its
// range the two ends, its sd that of a uniform ramp (exact sums). Kills
// th-rate-half (the least-squares slope halved).
TEST(TruthChecks, MeasureTemperatureGivesTheSlopeMeanAndRangeOfAStraightRamp) {
  TemperatureSeries s;
  const int n = 1001;
  for (int k = 0; k < n; ++k) {
    s.t_s.push_back(0.1 * k);
    s.temp_c.push_back(20 + 0.05 * 0.1 * k);
  }
  ThermalSession out;
  MeasureTemperature(s, &out);
  EXPECT_NEAR(out.rate_c_per_s, 0.05, 1e-12);
  EXPECT_NEAR(out.temperature_c, 20 + 0.05 * 50, 1e-12);
  EXPECT_NEAR(out.min_c, 20, 1e-12);
  EXPECT_NEAR(out.max_c, 25, 1e-12);
  // sd of k * h for k = 0..n-1 (n - 1 divisor): h sqrt(n (n + 1) / 12).
  EXPECT_NEAR(out.temperature_sd_c, 0.005 * std::sqrt(n * (n + 1) / 12.0), 1e-9);
}

// White noise only, a different density on each axis: the mean over a window
// of T seconds has variance N^2 / T, windows that do not overlap are
// uncorrelated, and there is no slow part to subtract (docs/theory.md §15).
// Kills mcn-axis-swap (each axis given another axis's noise model).
TEST(TruthChecks, MeanCovarianceFromWhiteNoiseIsEachAxissDensitySquaredOverTheWindow) {
  std::vector<PositionMean> positions;
  const double lengths[] = {10, 20, 30, 40};
  double t = 0;
  for (double len : lengths) {
    PositionMean p;
    p.label = "p";
    p.n_samples = 1001;
    // n samples from start to end stand for [start - dt/2, end + dt/2], dt = len / n.
    const double dt = len / 1001.0;
    p.start_s = t + 0.5 * dt;
    p.end_s = t + len - 0.5 * dt;
    positions.push_back(p);
    t += len + 5;  // a slew between the rests
  }
  RestNoiseResult noise;
  for (int i = 0; i < 3; ++i) {
    noise.gyro.figures[static_cast<std::size_t>(i)].white_noise_density = 1.0 + i;
    noise.accel.figures[static_cast<std::size_t>(i)].white_noise_density = 10.0 * (4 + i);
  }
  const MeanCovariance mc = MeanCovarianceFromNoise(positions, noise);
  ASSERT_TRUE(mc.Has(Sensor::kGyro) && mc.Has(Sensor::kAccel));
  for (int i = 0; i < 3; ++i)
    for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
      const double N = s == Sensor::kGyro ? 1.0 + i : 10.0 * (4 + i);
      const Eigen::MatrixXd& C = mc.Of(s)[static_cast<std::size_t>(i)];
      for (int p = 0; p < 4; ++p)
        for (int q = 0; q < 4; ++q) {
          const double truth = p == q ? N * N / lengths[p] : 0.0;
          EXPECT_NEAR(C(p, q), truth, 1e-9 * N * N) << ToString(s) << " axis " << i << " (" << p << ", " << q << ")";
        }
    }
}


// The rests' noise fit (FitRestNoise) on hand-made white noise, no prior:
// density N per channel (a different one per axis), 6 rests of 2000 samples
// at 10 Hz with motions between them. Over the trials the scatter of the
// fitted N over the rms of its reported 1-sigma must be 1 within
// SigmaBound(12) / sqrt(2 (n - 1)), and the mean of (fit - N) / sigma 0 within
// SigmaBound(12) / sqrt(n). Kills rn-term-sd-half (each term's sigma halved).
// At 150 trials the ratio is 0.91-1.10 and the mean z -0.25 to -0.39 on every
// channel: the non-negative fit reads N about 0.3 sigma low (docs/testing.md).
TEST(TruthChecks, RestNoiseWhiteNoiseSigmaMatchesTheScatterOfTheFit) {
  const int trials = test::McTrials(40);
  const int rests = 6, per_rest = 2000, gap = 300;
  const double rate = 10, density[6] = {0.5, 1.0, 2.0, 20.0, 30.0, 40.0};  // counts/sqrt(Hz)
  const double bound = test::SigmaBound(12);
  std::vector<double> sum(6, 0.0), sum2(6, 0.0), var_rep(6, 0.0);
  int used[6] = {0, 0, 0, 0, 0, 0};
  test::Normal normal(2112);
  for (int trial = 0; trial < trials; ++trial) {
    Recording rec;
    std::vector<StaticInterval> iv;
    const std::size_t n = static_cast<std::size_t>(rests * (per_rest + gap));
    for (std::size_t k = 0; k < n; ++k) {
      Eigen::Vector3d g, a;
      for (int c = 0; c < 6; ++c) {
        const double x = density[c] * std::sqrt(rate) * normal();  // white noise: sd N sqrt(rate)
        (c < 3 ? g : a)(c % 3) = x;
      }
      rec.t.push_back(static_cast<double>(k) / rate);
      rec.gyro.push_back(g);
      rec.accel.push_back(a);
    }
    for (int r = 0; r < rests; ++r) {
      StaticInterval s;
      s.i0 = static_cast<std::size_t>(r * (per_rest + gap));
      s.i1 = s.i0 + per_rest;
      s.mean.label = "r" + std::to_string(r);
      iv.push_back(s);
    }
    const RestNoiseResult fit = FitRestNoise(rec, iv, ImuModel{});
    for (int c = 0; c < 6; ++c) {
      const TriadNoiseModel& m = c < 3 ? fit.gyro : fit.accel;
      const double v = m.fitted[static_cast<std::size_t>(c % 3)].white_noise_density;
      const double sd = m.fitted_sd[static_cast<std::size_t>(c % 3)].white_noise_density;
      ASSERT_TRUE(v > 0 && sd > 0) << "trial " << trial << " channel " << c;
      const double e = v - density[c];
      sum[c] += e / sd;
      sum2[c] += e * e;
      var_rep[c] += sd * sd;
      ++used[c];
    }
  }
  for (int c = 0; c < 6; ++c) {
    const double ratio = std::sqrt(sum2[c] / var_rep[c]), mean_z = sum[c] / used[c];
    std::printf("channel %d: N %.3g, scatter / reported sigma %.3f, mean z %.3f over %d trials\n", c, density[c],
                ratio, mean_z, used[c]);
    EXPECT_NEAR(ratio, 1.0, bound * test::RatioSigma(used[c])) << "channel " << c;
    EXPECT_NEAR(mean_z, 0.0, bound / std::sqrt(static_cast<double>(used[c]))) << "channel " << c;
  }
}

// The same fit on white noise plus a random walk K that dominates the Allan
// curve beyond a few seconds (N 1 counts/sqrt(Hz), K 0.5 counts/sqrt(s), 6
// rests of 200 s at 10 Hz, the walk continuing through the motions): K is
// determined by the rests on every channel and trial, and the mean of
// (fit - K) / sigma over the trials is 0 within SigmaBound(6) / sqrt(n).
// Kills rn-random-walk-scale (K from K^2/2 instead of K^2/3: 22 % high),
// which the preset test cannot see (its rests are too short to determine K).
// It failed (mean z -0.5 to -0.8: K read 0.6 sigma low) while the fit kept
// the flat B and the ramp R, which this process lacks: fitted non-negatively
// they took a positive share from K. FitRestNoise now refits with the terms
// the curve shows only (docs/theory.md §15.8).
TEST(TruthChecks, RestNoiseRandomWalkIsRecoveredWithinItsSigma) {
  const int trials = test::McTrials(30);
  const int rests = 6, per_rest = 2000, gap = 300;
  const double rate = 10, N = 1.0, K = 0.5;
  const double bound = test::SigmaBound(6);
  std::vector<double> sum(6, 0.0);
  int used = 0;
  test::Normal normal(4711);
  for (int trial = 0; trial < trials; ++trial) {
    Recording rec;
    std::vector<StaticInterval> iv;
    const std::size_t n = static_cast<std::size_t>(rests * (per_rest + gap));
    double walk[6] = {0, 0, 0, 0, 0, 0};
    for (std::size_t k = 0; k < n; ++k) {
      Eigen::Vector3d g, a;
      for (int c = 0; c < 6; ++c) {
        walk[c] += K / std::sqrt(rate) * normal();  // rate random walk: increments K sqrt(dt)
        (c < 3 ? g : a)(c % 3) = walk[c] + N * std::sqrt(rate) * normal();
      }
      rec.t.push_back(static_cast<double>(k) / rate);
      rec.gyro.push_back(g);
      rec.accel.push_back(a);
    }
    for (int r = 0; r < rests; ++r) {
      StaticInterval s;
      s.i0 = static_cast<std::size_t>(r * (per_rest + gap));
      s.i1 = s.i0 + per_rest;
      s.mean.label = "r" + std::to_string(r);
      iv.push_back(s);
    }
    const RestNoiseResult fit = FitRestNoise(rec, iv, ImuModel{});
    for (int c = 0; c < 6; ++c) {
      const TriadNoiseModel& m = c < 3 ? fit.gyro : fit.accel;
      const std::size_t i = static_cast<std::size_t>(c % 3);
      ASSERT_EQ(m.source[2][i], NoiseSource::kRests) << "trial " << trial << " channel " << c;
      sum[static_cast<std::size_t>(c)] += (m.fitted[i].random_walk - K) / m.fitted_sd[i].random_walk;
    }
    ++used;
  }
  for (int c = 0; c < 6; ++c) {
    const double mean_z = sum[static_cast<std::size_t>(c)] / used;
    std::printf("channel %d: K %.3g, mean z %.3f over %d trials\n", c, K, mean_z, used);
    EXPECT_NEAR(mean_z, 0.0, bound / std::sqrt(static_cast<double>(used))) << "channel " << c;
  }
}

}  // namespace
}  // namespace strapcal
