#include "strapcal/allan.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "../bench/allan_reference.hpp"
#include "strapcal/error.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

using strapcal::Allan;
using strapcal::AllanCurve;
using strapcal::AllanInput;
using strapcal::AllanOptions;
using strapcal::TauSelection;

namespace {

using strapcal::test::Normal;

// Overlapping ADEV by direct summation of m-sample averages (long double).
double ReferenceAdev(const std::vector<double>& y, std::size_t m) {
  const std::size_t n = y.size();
  std::vector<long double> avg(n - m + 1);
  for (std::size_t k = 0; k + m <= n; ++k) {
    long double s = 0;
    for (std::size_t i = 0; i < m; ++i) s += y[k + i];
    avg[k] = s / m;
  }
  long double sum = 0;
  for (std::size_t k = 0; k + 2 * m <= n; ++k) {
    const long double d = avg[k + m] - avg[k];
    sum += d * d;
  }
  return static_cast<double>(std::sqrt(sum / (2.0L * (n + 1 - 2 * m))));
}

AllanOptions Options(double rate_hz, TauSelection taus = TauSelection::kOctave) {
  AllanOptions o;
  o.sample_rate_hz = rate_hz;
  o.taus = taus;
  return o;
}

// Allan variance of a first-order Gauss–Markov process (variance s², correlation time T).
double GaussMarkovAvar(double tau, double s, double T) {
  const double x = tau / T;
  return 2 * s * s * T / tau * (1 - (T / (2 * tau)) * (3 - 4 * std::exp(-x) + std::exp(-2 * x)));
}

// A simulated gyro channel: white rate noise N (u/√Hz), a sum of Gauss–Markov
// processes standing in for flicker (bias instability), and rate random walk K (u/√s).
struct Simulated {
  static constexpr double kRate = 50.0;   // Hz
  static constexpr double kN = 1e-3;      // rad/s/sqrt(Hz)
  static constexpr double kK = 1.5e-3;    // rad/s/sqrt(s)
  // Flicker from Gauss–Markov processes with T = 0.01·4^j s (j = 0…8) and equal
  // variances s² = B² ln 4 / π, flat at about 0.664 B = 1.8e-3 rad/s from 0.03 s to 1000 s.
  static constexpr int kGm = 9;
  static constexpr double kGmSigma = 1.83e-3;  // rad/s, each GM process
  static double GmT(int j) { return 0.02 * std::pow(4.0, j); }  // s

  static std::vector<double> Make(std::size_t n, std::uint64_t seed) {
    Normal g(seed);
    const double dt = 1 / kRate;
    std::vector<double> y(n);
    double phi[kGm], q[kGm], x[kGm];
    for (int j = 0; j < kGm; ++j) {
      phi[j] = std::exp(-dt / GmT(j));
      q[j] = kGmSigma * std::sqrt(1 - phi[j] * phi[j]);
      x[j] = kGmSigma * g();
    }
    double rw = 0;
    for (std::size_t k = 0; k < n; ++k) {
      double v = kN / std::sqrt(dt) * g() + rw;
      for (int j = 0; j < kGm; ++j) {
        x[j] = phi[j] * x[j] + q[j] * g();
        v += x[j];
      }
      rw += kK * std::sqrt(dt) * g();
      y[k] = v;
    }
    return y;
  }
  static double TrueAdev(double tau) {
    double v = kN * kN / tau + kK * kK * tau / 3;
    for (int j = 0; j < kGm; ++j) v += GaussMarkovAvar(tau, kGmSigma, GmT(j));
    return std::sqrt(v);
  }
  // IEEE 952 reading of the true curve: its minimum / 0.664.
  static double TrueBiasInstability() {
    double best = 1e300;
    for (double lt = -2; lt <= 4; lt += 1e-3) best = std::min(best, TrueAdev(std::pow(10.0, lt)));
    return best / 0.664;
  }
};

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream s;
  s << f.rdbuf();
  return s.str();
}

struct CliRun {
  int code;
  std::string err, out;
};
CliRun RunCli(const std::string& args, const std::string& dir) {
  const std::string out = dir + "/stdout.txt", err = dir + "/stderr.txt";
  const std::string cmd = std::string(STRAPCAL_CLI) + " " + args + " >" + out + " 2>" + err;
  const int rc = std::system(cmd.c_str());
  return {WEXITSTATUS(rc), Slurp(err), Slurp(out)};
}

std::string TempDir(const std::string& name) {
  const auto d = std::filesystem::temp_directory_path() / ("strapcal_allan_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d.string();
}

}  // namespace

// ---------------------------------------------------------------- estimator

TEST(Allan, MatchesDirectSummationOnAShortSeriesToOnePartIn1e12) {
  Normal g(7);
  std::vector<double> y(1000);
  for (std::size_t k = 0; k < y.size(); ++k) y[k] = 9.80665 + 1e-3 * g() + 1e-6 * k;  // offset + drift
  const AllanCurve c = Allan(y, Options(200.0, TauSelection::kAll));
  ASSERT_EQ(c.tau_s.size(), 499u);
  for (std::size_t i = 0; i < c.tau_s.size(); ++i) {
    const std::size_t m = i + 1;
    EXPECT_DOUBLE_EQ(c.tau_s[i], m / 200.0);
    EXPECT_EQ(c.n_clusters[i], y.size() + 1 - 2 * m);
    const double ref = ReferenceAdev(y, m);
    EXPECT_NEAR(c.adev[i], ref, 1e-12 * ref) << "m = " << m;
  }
}

TEST(Allan, KeepsFullPrecisionOnALongRecordWithALargeOffset) {
  // 4 M samples of 1e-3 m/s^2 noise on 9.8 m/s^2: the offset must not cost digits.
  Normal g(11);
  std::vector<double> noise(1 << 22), offset(noise.size());
  for (std::size_t k = 0; k < noise.size(); ++k) {
    noise[k] = 1e-3 * g();
    offset[k] = noise[k] + 9.80665;
  }
  const AllanCurve a = Allan(noise, Options(100.0)), b = Allan(offset, Options(100.0));
  ASSERT_EQ(a.adev.size(), b.adev.size());
  for (std::size_t i = 0; i < a.adev.size(); ++i) EXPECT_NEAR(b.adev[i], a.adev[i], 1e-9 * a.adev[i]);
}

TEST(Allan, OctaveAndDecadeSelectionsMatchAllantools) {
  AllanOptions o = Options(100.0);
  const auto oct = strapcal::AllanAveragingFactors(10'000'000, o);
  ASSERT_EQ(oct.size(), 23u);  // allantools: 0.01 s … 41,943 s
  EXPECT_EQ(oct.back(), 1u << 22);
  o.taus = TauSelection::kDecade;
  const auto dec = strapcal::AllanAveragingFactors(1000, o);
  EXPECT_EQ(dec, (std::vector<std::size_t>{1, 2, 4, 10, 20, 40, 100, 200, 400}));
  int per = 0;
  EXPECT_EQ(strapcal::ParseTauSelection("5-per-decade", &per), TauSelection::kPerDecade);
  o.taus = TauSelection::kPerDecade;
  o.taus_per_decade = per;
  const auto pd = strapcal::AllanAveragingFactors(2001, o);
  EXPECT_EQ(pd, (std::vector<std::size_t>{1, 2, 3, 4, 6, 10, 16, 25, 40, 63, 100, 158, 251, 398, 631, 1000}));
}

TEST(Allan, MatchesOnePassPerTauToOnePartIn1e12WhateverTheLengthTauListOrThreadCount) {
  // The algorithm before the cache-blocked pass (bench/allan_reference.hpp) as
  // the reference; the thread count does not change a bit.
  struct Case {
    std::size_t n;
    TauSelection taus;
    std::size_t channels;
  };
  const Case cases[] = {{3, TauSelection::kOctave, 1},       {5, TauSelection::kAll, 2},
                        {2047, TauSelection::kOctave, 1},    {2048, TauSelection::kOctave, 2},
                        {2049, TauSelection::kAll, 1},       {4099, TauSelection::kDecade, 3},
                        {65536 * 9 + 2048 * 3 + 7, TauSelection::kOctave, 2},
                        {300001, TauSelection::kPerDecade, 1}, {1 << 20, TauSelection::kOctave, 1}};
  Normal g(21);
  double worst = 0;
  for (const Case& cs : cases) {
    std::vector<AllanInput> in(cs.channels);
    std::vector<std::vector<double>> raw;
    for (std::size_t c = 0; c < cs.channels; ++c) {
      in[c].name = "c" + std::to_string(c);
      in[c].samples.resize(cs.n);
      for (std::size_t k = 0; k < cs.n; ++k) in[c].samples[k] = 3.0 + 1e-2 * g() + 1e-7 * double(k) * (c + 1);
      raw.push_back(in[c].samples);
    }
    AllanOptions o = Options(100.0, cs.taus);
    o.fit_terms = false;
    const std::vector<std::size_t> ms = strapcal::AllanAveragingFactors(cs.n, o);
    const auto ref = strapcal_reference::OldAllanAdev(raw, ms, 1);
    o.num_threads = 1;
    const auto one = Allan(in, o);
    for (std::size_t c = 0; c < cs.channels; ++c)
      for (std::size_t i = 0; i < ms.size(); ++i) {
        EXPECT_NEAR(one.channels[c].adev[i], ref[c][i], 1e-12 * ref[c][i])
            << "n = " << cs.n << ", m = " << ms[i] << ", channel " << c;
        worst = std::max(worst, std::fabs(one.channels[c].adev[i] / ref[c][i] - 1));
      }
    for (int threads : {2, 3}) {
      o.num_threads = threads;
      const auto res = Allan(in, o);
      for (std::size_t c = 0; c < cs.channels; ++c)
        EXPECT_EQ(res.channels[c].adev, one.channels[c].adev) << "n = " << cs.n << ", " << threads << " threads";
    }
  }
  std::printf("largest relative difference from one pass per tau: %.3g\n", worst);
}

TEST(Allan, MatchesOnePassPerTauOverManySweepsOfTaus) {
  Normal g(22);
  std::vector<double> y(5000);
  for (double& v : y) v = g();
  AllanOptions o = Options(10.0, TauSelection::kAll);  // 2499 τ: 79 sweeps
  o.fit_terms = false;
  const auto ms = strapcal::AllanAveragingFactors(y.size(), o);
  const auto ref = strapcal_reference::OldAllanAdev({y}, ms, 1);
  const AllanCurve c = Allan(y, o);
  for (std::size_t i = 0; i < ms.size(); ++i) EXPECT_NEAR(c.adev[i], ref[0][i], 1e-12 * ref[0][i]) << "m = " << ms[i];
}

TEST(Allan, MatchesDirectSummationAcrossSeveralTilesToOnePartIn1e12) {
  Normal g(23);
  std::vector<double> y(200003);  // 98 blocks of 2048 terms in 4 tiles, partial last blocks
  for (std::size_t k = 0; k < y.size(); ++k) y[k] = -1.5 + 1e-3 * g() + 1e-9 * k;
  AllanOptions o = Options(100.0);
  o.tau_max_s = 0.64;  // m = 1 … 64
  const AllanCurve c = Allan(y, o);
  ASSERT_EQ(c.adev.size(), 7u);
  for (std::size_t i = 0; i < c.adev.size(); ++i) {
    const std::size_t m = std::size_t{1} << i;
    const double ref = ReferenceAdev(y, m);
    EXPECT_NEAR(c.adev[i], ref, 1e-12 * ref) << "m = " << m;
  }
}

TEST(Allan, GivesTheSameNumbersOnOneThreadAndOnFour) {
  Normal g(3);
  std::vector<AllanInput> a(3), b;
  for (auto& c : a) {
    c.name = "c";
    c.samples.resize(100000);
    for (double& v : c.samples) v = g();
  }
  b = a;
  AllanOptions o = Options(50.0);
  o.num_threads = 1;
  const auto ra = Allan(std::move(a), o);
  o.num_threads = 4;
  const auto rb = Allan(std::move(b), o);
  for (std::size_t c = 0; c < 3; ++c) EXPECT_EQ(ra.channels[c].adev, rb.channels[c].adev);
}

TEST(Allan, WhiteNoiseAloneGivesSlopeMinusOneHalfWithinTwoHundredthsUpToTauOfNOverTen) {
  for (std::uint64_t seed : {1, 2, 3, 4}) {
    Normal g(seed);
    std::vector<double> y(1 << 20);
    for (double& v : y) v = 0.01 * g();
    const AllanCurve c = Allan(y, Options(100.0));
    // Weighted least-squares slope of log σ on log τ (weights: edf, the inverse variance of ln σ up to 2).
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (std::size_t i = 0; i < c.tau_s.size(); ++i) {
      if (c.tau_s[i] * 100.0 > y.size() / 10.0) break;
      const double w = c.edf[i], x = std::log(c.tau_s[i]), l = std::log(c.adev[i]);
      sw += w; sx += w * x; sy += w * l; sxx += w * x * x; sxy += w * x * l;
    }
    const double slope = (sw * sxy - sx * sy) / (sw * sxx - sx * sx);
    EXPECT_NEAR(slope, -0.5, 0.02) << "seed " << seed;
    // N within nσ (4 seeds) of truth, σ from the record length: σ̂²(τ₀) has
    // ν = AllanEdf(n + 1, 1, white FM) ≈ 2n/3 degrees of freedom, so N from it
    // alone has relative σ √(2/ν)/2 = 0.085 % here; the fit over several τ,
    // each less precise, is allowed twice that.
    const double n0 = 0.01 / std::sqrt(100.0);
    const double rel = std::sqrt(2 / strapcal::AllanEdf(y.size() + 1, 1, 0)) / 2;
    const double tol = strapcal::test::SigmaBound(4) * 2 * rel * n0;
    EXPECT_NEAR(c.terms.white_noise_density.value, n0, tol) << "seed " << seed;
    std::printf("seed %d: N/N0 - 1 = %.5f, tolerance %.5f, reported sd/N %.5f\n", static_cast<int>(seed),
                c.terms.white_noise_density.value / n0 - 1, tol / n0, c.terms.white_noise_density.sd / n0);
  }
}

// N within 2 %: its σ here is 0.19 %, but the truth kN is not quite the white
// level of this signal (the Gauss-Markov stand-in for flicker is not flicker
// at short τ: N reads 0.9-1.5 % low on every seed). The pure white-noise test
// above checks N to a few σ from the record length.
TEST(Allan, RecoversArwWithinTwoPercentRrwWithinFivePercentAndBiasInstabilityWithinFifteenPercent) {
  const double b_true = Simulated::TrueBiasInstability();
  for (std::uint64_t seed : {101, 202, 303}) {
    const std::vector<double> y = Simulated::Make(1 << 21, seed);
    const AllanCurve c = Allan(y, Options(Simulated::kRate));
    const auto& t = c.terms;
    EXPECT_NEAR(t.white_noise_density.value / Simulated::kN, 1.0, 0.02) << "seed " << seed;
    std::printf("seed %d: sd(N)/N %.5f, sd(K)/K %.5f\n", static_cast<int>(seed), t.white_noise_density.sd / t.white_noise_density.value,
                t.random_walk.sd / t.random_walk.value);
    EXPECT_NEAR(t.random_walk.value / Simulated::kK, 1.0, 0.05) << "seed " << seed;
    EXPECT_NEAR(t.bias_instability.value / b_true, 1.0, 0.15) << "seed " << seed;
    std::printf("seed %d: N/N0 = %.4f  K/K0 = %.4f  B/B0 = %.4f (B0 = %.4g)\n", static_cast<int>(seed),
                t.white_noise_density.value / Simulated::kN, t.random_walk.value / Simulated::kK,
                t.bias_instability.value / b_true, b_true);
    EXPECT_LT(t.white_noise_density.tau_max_s, t.bias_instability.tau_min_s);
    EXPECT_LT(t.bias_instability.tau_max_s, t.random_walk.tau_min_s);
    EXPECT_EQ(t.white_noise_density.unit, "rad/s/sqrt(Hz)");
    EXPECT_EQ(t.random_walk.unit, "rad/s/sqrt(s)");
    EXPECT_GT(t.white_noise_density.sd, 0);
    EXPECT_LT(t.white_noise_density.sd, 0.05 * t.white_noise_density.value);
  }
}

// The covariance of the Allan variances (docs/allan.md, "Term uncertainty"):
// its diagonal is the variance 2σ⁴/edf of NIST SP 1065's EDF formulas (an
// independent derivation: Greenhall's fits), for each noise type alone.
TEST(AllanCovariance, DiagonalIsTwoSigmaToTheFourthOverTheEdfForEachNoiseType) {
  const std::size_t n = 1 << 16;
  const double dt = 0.02;
  struct Noise {
    int alpha;
    std::array<double, 5> c;
    double tol;  // the EDF formulas are fits: white FM to a few %, RW FM and flicker to about 10 % (RW FM: 5-8 % low)
  };
  for (const Noise& z : {Noise{0, {0, 1e-6, 0, 0, 0}, 0.03}, Noise{-2, {0, 0, 0, 4e-8, 0}, 0.10},
                         Noise{-1, {0, 0, 1e-6, 0, 0}, 0.12}}) {
    // RW FM from m = 4: its g is the continuous-time one (relative error of order 1/m²).
    for (std::size_t m = z.alpha == -2 ? 4 : 1; m <= n / 8; m *= 4) {
      const double tau = m * dt;
      double s2 = 0;
      for (int p = 0; p < 5; ++p) s2 += z.c[p] * std::pow(tau, p - 2);
      const double v = strapcal::AllanVarianceCovariance(m, m, n, dt, z.c);
      const double expect = 2 * s2 * s2 / strapcal::AllanEdf(n + 1, m, z.alpha);
      EXPECT_NEAR(v / expect, 1.0, z.tol) << "alpha " << z.alpha << " m " << m;
    }
  }
  // Symmetric, and NaN when the cluster does not fit.
  const std::array<double, 5> c = {1e-9, 1e-6, 1e-7, 4e-8, 0};
  const double c12 = strapcal::AllanVarianceCovariance(3, 40, n, dt, c);
  EXPECT_NEAR(strapcal::AllanVarianceCovariance(40, 3, n, dt, c), c12, 1e-12 * c12);
  EXPECT_TRUE(std::isnan(strapcal::AllanVarianceCovariance(n, 1, n, dt, c)));
}

// The covariance of the Allan variances at m_i and m_j of an n-sample record,
// summed exactly over every lag h: 2 Σ_h N(h) R(h)² / (4 τ_i² τ_j² M_i M_j),
// R the double second difference of the phase covariance g(h) (h in samples,
// long double: far from the centre R is a small difference of large g).
namespace {
template <class G>
double ExactAllanVarianceCovariance(double mi, double mj, std::size_t n, double dt, const G& g) {
  const double Mi = n + 1.0 - 2 * mi, Mj = n + 1.0 - 2 * mj, alpha[3] = {1, -2, 1};
  long double sum = 0;
  for (double h = -(Mi - 1); h <= Mj - 1; h += 1) {
    long double r = 0;
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) r += alpha[a] * alpha[b] * g(h + b * mj - a * mi);
    const double pairs = std::min(Mi, Mj - h) - std::max(0.0, -h);
    if (pairs > 0) sum += pairs * r * r;
  }
  const double ti = mi * dt, tj = mj * dt;
  return static_cast<double>(2 * sum / (4 * ti * ti * tj * tj * Mi * Mj));
}
}  // namespace

// Flicker FM is the one noise whose R(h) never vanishes: the covariance must
// equal the exact sum 2 Σ_h N(h) R(h)² / (4 τ_i² τ_j² M_i M_j) over every lag
// of the record, computed here from docs/allan.md's g(u) = c₀ u² ln u / (4 ln 2),
// tail included (beyond 40(m_i + m_j) it is 2e-7 to 5e-7 of the whole here;
// the sum and the code agree to 2e-10).
TEST(AllanCovariance, FlickerCovarianceEqualsTheExactSumOverEveryLagOfTheRecord) {
  const std::size_t n = 50000;
  const double dt = 0.02, c0 = 1e-6;
  const std::array<double, 5> c = {0, 0, c0, 0, 0};
  auto g = [&](double h) {  // long double: far from the centre R is a small difference of large g
    const long double u = std::abs(h) * static_cast<long double>(dt);
    return u > 0 ? c0 * u * u * std::log(u) / (4 * std::log(2.0L)) : 0.0L;
  };
  for (const auto& [mi, mj] : {std::pair<int, int>{1, 32}, {4, 16}, {8, 8}}) {
    const double exact = ExactAllanVarianceCovariance(mi, mj, n, dt, g);
    const double v = strapcal::AllanVarianceCovariance(mi, mj, n, dt, c);
    EXPECT_NEAR(v / exact, 1.0, 1e-8) << "m_i " << mi << " m_j " << mj;
  }
}

// Pairs whose lags reach beyond 4096 (m_i + m_j > 51 with flicker, > 2048
// without) are summed by quadrature, the logarithms at its nodes cached per
// geometry (m_i, m_j, N, flicker) and shared by the fits that follow: the
// value must be the direct quadrature's to the bit, whatever came before.
// Geometries used by no other test, so the cache is cold on first use.
TEST(AllanCovariance, CachedQuadratureGivesTheDirectQuadraturesBitsWhateverCameBefore) {
  const double dt = 0.01;
  const std::vector<std::array<double, 5>> coefs = {
      {2e-9, 1e-6, 1e-7, 4e-8, 0}, {0, 3e-6, 0, 0, 0}, {0, 0, 5e-7, 0, 0}, {1e-8, 2e-6, 3e-7, 0, 0}, {0, 1e-6, 0, 1e-7, 0}};
  struct Geometry {
    std::size_t mi, mj, n;
  };
  const std::vector<Geometry> geometries = {{7, 96, 40017}, {96, 7, 40017}, {7, 96, 30011}, {48, 48, 40017},
                                            {1030, 2050, 40017}, {1030, 2050, 30011}, {256, 1030, 30011}};
  // Every coefficient set on every geometry, twice over, in an order that
  // fills the cache with one set and reads it with the others.
  for (int pass = 0; pass < 2; ++pass)
    for (const auto& c : coefs)
      for (const Geometry& g : geometries) {
        const double fast = strapcal::AllanVarianceCovariance(g.mi, g.mj, g.n, dt, c);
        const double direct = strapcal::detail::AllanVarianceCovarianceDirect(g.mi, g.mj, g.n, dt, c);
        EXPECT_EQ(std::memcmp(&fast, &direct, sizeof fast), 0)
            << "m_i " << g.mi << " m_j " << g.mj << " N " << g.n << " c[2] " << c[2] << ": " << fast << " vs " << direct;
      }
}

// The quadrature branch against the exact sum over every lag (as the test
// above for integer lags), for two records sharing their τ and for the same
// pair with and without flicker one after the other: a cached geometry must
// never serve another record length or noise type. Flicker's quadrature of
// the sum over lags is good to about (1/m)² (docs/allan.md: the continuous-
// time form), 2/min(m)² is the bound; a wrong N or range is off by 1e-2 or more.
TEST(AllanCovariance, QuadratureBranchEqualsTheExactSumForEachRecordLengthAndNoiseType) {
  const double dt = 0.01;
  auto exact = [&](std::size_t mi_, std::size_t mj_, std::size_t n, const std::array<double, 5>& c) {
    const long double un = c[1] * dt / 2, ub = c[2] * dt * dt / (4 * std::log(2.0L));
    auto g = [&](double h) {
      const long double a = std::abs(h);
      return -un * a + (a > 0 ? ub * a * a * std::log(a) : 0.0L);
    };
    return ExactAllanVarianceCovariance(static_cast<double>(mi_), static_cast<double>(mj_), n, dt, g);
  };
  const std::array<double, 5> white = {0, 1e-6, 0, 0, 0}, flicker = {0, 1e-6, 2e-7, 0, 0};
  struct Case {
    std::size_t mi, mj, n;
    std::array<double, 5> c;
  };
  for (const Case& k : {Case{24, 200, 20023, flicker}, Case{24, 200, 9013, flicker}, Case{1100, 1900, 20023, white},
                        Case{1100, 1900, 20023, flicker}}) {
    const double v = strapcal::AllanVarianceCovariance(k.mi, k.mj, k.n, dt, k.c);
    const double m = static_cast<double>(std::min(k.mi, k.mj));
    EXPECT_NEAR(v / exact(k.mi, k.mj, k.n, k.c), 1.0, 2 / (m * m)) << "m_i " << k.mi << " m_j " << k.mj << " N " << k.n
                                                              << " flicker " << (k.c[2] > 0);
  }
}

TEST(Allan, ConfidenceIntervalsCoverTheTrueDeviationAboutTwoThirdsOfTheTime) {
  // White FM, 1σ intervals from the EDF: the coverage over 400 records must be near 68.3 %.
  const std::size_t trials = 400, n = 4096;
  std::vector<int> covered(12, 0);
  std::size_t ntau = 0;
  for (std::size_t s = 0; s < trials; ++s) {
    Normal g(1000 + s);
    std::vector<double> y(n);
    for (double& v : y) v = g();
    const AllanCurve c = Allan(y, Options(1.0));
    ntau = std::min<std::size_t>(c.tau_s.size(), 10);
    for (std::size_t i = 0; i < ntau; ++i) {
      const double truth = 1.0 / std::sqrt(c.tau_s[i]);
      covered[i] += c.adev_low[i] <= truth && truth <= c.adev_high[i];
    }
  }
  for (std::size_t i = 0; i < ntau; ++i) {
    EXPECT_GT(covered[i], 0.60 * trials) << "m = " << (1 << i);
    EXPECT_LT(covered[i], 0.77 * trials) << "m = " << (1 << i);
  }
}

TEST(AllanChiSquareQuantile, MatchesTabulatedValues) {
  EXPECT_NEAR(strapcal::ChiSquareQuantile(0.975, 1), 5.023886187314888, 1e-10);
  EXPECT_NEAR(strapcal::ChiSquareQuantile(0.025, 10), 3.246972780236841, 1e-10);
  EXPECT_NEAR(strapcal::ChiSquareQuantile(0.5, 2), 2 * std::log(2.0), 1e-12);
  EXPECT_NEAR(strapcal::ChiSquareQuantile(0.95, 100), 124.3421134, 1e-6);
  // Non-integer dof: reference from an independent series-and-bisection evaluation of P(1.75, x/2) = 0.05.
  EXPECT_NEAR(strapcal::ChiSquareQuantile(0.05, 3.5), 0.5200687108448128, 1e-10);
  const double x = strapcal::ChiSquareQuantile(0.15865525393145707, 1e6);
  EXPECT_NEAR(x, 1e6 - std::sqrt(2e6), 2.0);
}

TEST(AllanTermEngineering, ConvertsRadiansToDegreesPerRootHourAndMetresToMicroG) {
  double v = 0;
  std::string u;
  ASSERT_TRUE(strapcal::AllanTermEngineering("rad/s", "white_noise_density", strapcal::units::kDegPerSqrtHour, &v, &u));
  EXPECT_DOUBLE_EQ(v, 1.0);
  EXPECT_EQ(u, "deg/sqrt(h)");
  ASSERT_TRUE(strapcal::AllanTermEngineering("m/s^2", "white_noise_density", 9.80665e-6, &v, &u));
  EXPECT_NEAR(v, 1.0, 1e-12);
  EXPECT_EQ(u, "ug/sqrt(Hz)");
  EXPECT_FALSE(strapcal::AllanTermEngineering("V", "white_noise_density", 1.0, &v, &u));
}

// ---------------------------------------------------------------- errors

TEST(Allan, RejectsANonFiniteSampleNamingTheChannelAndIndex) {
  std::vector<AllanInput> in(1);
  in[0].name = "gy";
  in[0].samples.assign(100, 0.5);
  in[0].samples[42] = std::nan("");
  try {
    Allan(std::move(in), Options(100.0));
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "channel gy: sample 42 is not finite (nan)");
  }
}

TEST(Allan, RejectsATauLongerThanTheRecordCanGive) {
  AllanOptions o = Options(100.0, TauSelection::kList);
  o.tau_list_s = {0.01, 10.0};
  try {
    strapcal::AllanAveragingFactors(1000, o);
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "record too short for tau = 10 s: 1000 samples at 100 Hz (10 s) allow tau <= 4.99 s");
  }
  try {
    strapcal::AllanAveragingFactors(2, Options(100.0));
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "record too short: 2 samples; need at least 3 for an Allan deviation");
  }
}

TEST(Allan, RefusesEveryTauOnALongRecordInsteadOfRunningForHours) {
  try {
    strapcal::AllanAveragingFactors(10'000'000, Options(100.0, TauSelection::kAll));
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "tau selection all on 10000000 samples needs about 5e+13 operations; use octave, decade, "
                           "<n>-per-decade or a smaller tau_max_s");
  }
}

TEST(Allan, RejectsAMissingSampleRate) {
  try {
    Allan(std::vector<double>(100, 1.0), AllanOptions{});
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "invalid option: sample_rate_hz = nan (Hz); expected > 0");
  }
}

TEST(AllanSampling, ReportsTheJitterOfNonUniformTimestamps) {
  std::vector<double> t(100);
  for (std::size_t k = 0; k < t.size(); ++k) t[k] = 0.01 * k;
  t[50] += 0.003;
  try {
    strapcal::CheckUniformSampling(t);
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(),
                 "timestamps are not uniform: mean interval 0.01 s, jitter 0.003 s (30 % of the interval) exceeds the "
                 "tolerance of 1 %; resample the record first");
  }
  t[50] = t[49];
  try {
    strapcal::CheckUniformSampling(t);
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "timestamps are not increasing at sample 50: t = 0.49 s after 0.49 s");
  }
}

TEST(AllanResample, InterpolatesLinearlyOntoTheUniformGrid) {
  const std::vector<double> t = {0.0, 0.011, 0.019, 0.03, 0.04}, y = {0.0, 1.1, 1.9, 3.0, 4.0};
  const auto r = strapcal::ResampleUniform(t, y, 100.0);
  ASSERT_EQ(r.size(), 5u);
  for (std::size_t k = 0; k < r.size(); ++k) EXPECT_NEAR(r[k], static_cast<double>(k), 1e-12);
}

// ---------------------------------------------------------------- command line

namespace {
std::string WriteCsv(const std::string& dir, std::size_t n, std::uint64_t seed, double jitter = 0) {
  Normal g(seed);
  const std::string path = dir + "/rec.csv";
  std::FILE* f = std::fopen(path.c_str(), "w");
  std::fprintf(f, "t,gx,gy,gz,ax,ay,az\n");
  for (std::size_t k = 0; k < n; ++k)
    std::fprintf(f, "%.6f,%.9e,%.9e,%.9e,%.9e,%.9e,%.9e\n", k * 0.01 + (k == n / 2 ? jitter : 0.0), 1e-3 * g(),
                 1e-3 * g(), 1e-3 * g(), 9.80665 + 1e-2 * g(), 1e-2 * g(), 1e-2 * g());
  std::fclose(f);
  return path;
}
}  // namespace

TEST(AllanCli, WritesJsonWithTheFixedNamesAndAKalibrYaml) {
  const std::string dir = TempDir("cli");
  const std::string csv = WriteCsv(dir, 20000, 5);
  const CliRun r = RunCli("allan " + csv + " --out " + dir + "/allan.json --kalibr " + dir + "/imu.yaml", dir);
  ASSERT_EQ(r.code, 0) << r.err;
  const auto j = nlohmann::json::parse(Slurp(dir + "/allan.json"));
  ASSERT_TRUE(j.contains("channels"));
  for (const char* ch : {"gx", "gy", "gz", "ax", "ay", "az"}) {
    const auto& c = j["channels"][ch];
    for (const char* key : {"tau_s", "adev", "adev_low", "adev_high", "n_clusters"}) EXPECT_TRUE(c.contains(key)) << ch << key;
    for (const char* key : {"white_noise_density", "bias_instability", "random_walk", "quantization", "rate_ramp"})
      for (const char* f : {"value", "sd", "tau_min_s", "tau_max_s", "unit"}) EXPECT_TRUE(c[key].contains(f)) << ch << key << f;
  }
  const double n_gx = j["channels"]["gx"]["white_noise_density"]["value"];
  EXPECT_NEAR(n_gx, 1e-4, 0.1e-4);  // 1e-3 rad/s per sample at 100 Hz: 1e-4 rad/s/sqrt(Hz)
  EXPECT_EQ(j["channels"]["ax"]["white_noise_density"]["unit"], "m/s^2/sqrt(Hz)");
  const std::string yaml = Slurp(dir + "/imu.yaml");
  for (const char* key : {"gyroscope_noise_density:", "gyroscope_random_walk:", "accelerometer_noise_density:",
                          "accelerometer_random_walk:", "update_rate: 100"})
    EXPECT_NE(yaml.find(key), std::string::npos) << key;
  EXPECT_NE(r.out.find("white_noise_density"), std::string::npos);
  EXPECT_EQ(r.err, "");  // no progress bar when stderr is not a terminal
  std::filesystem::remove_all(dir);
}

TEST(AllanCli, RejectsANonFiniteSampleWithFileAndLine) {
  const std::string dir = TempDir("nan");
  const std::string csv = dir + "/rec.csv";
  std::FILE* f = std::fopen(csv.c_str(), "w");
  std::fprintf(f, "t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.01,1,nan,3,4,5,6\n");
  std::fclose(f);
  const CliRun r = RunCli("allan " + csv + " --out " + dir + "/a.json", dir);
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.err, "strapcal allan: " + csv + ":3:8: column 3 \"gy\" (rad/s): expected a finite number, found \"nan\"\n");
  EXPECT_FALSE(std::filesystem::exists(dir + "/a.json"));
  std::filesystem::remove_all(dir);
}

TEST(AllanCli, RejectsNonUniformTimestampsReportingTheJitter) {
  const std::string dir = TempDir("jit");
  const std::string csv = WriteCsv(dir, 1000, 9, 0.004);
  const CliRun r = RunCli("allan " + csv + " --out " + dir + "/a.json", dir);
  EXPECT_EQ(r.code, 1);
  EXPECT_EQ(r.err, "strapcal allan: " + csv +
                       ": timestamps are not uniform: mean interval 0.01 s, jitter 0.004 s (40 % of the interval) "
                       "exceeds the tolerance of 1 %; resample the record first (--resample)\n");
  const CliRun ok = RunCli("allan " + csv + " --resample --out " + dir + "/a.json", dir);
  EXPECT_EQ(ok.code, 0) << ok.err;
  std::filesystem::remove_all(dir);
}

TEST(AllanCli, RejectsAnUnknownChannelAsBadUsage) {
  const std::string dir = TempDir("chan");
  const std::string csv = WriteCsv(dir, 100, 1);
  const CliRun r = RunCli("allan " + csv + " --channels gx,qq --out " + dir + "/a.json", dir);
  EXPECT_EQ(r.code, 2);
  EXPECT_EQ(r.err, "strapcal allan: unknown channel \"qq\"; expected gx, gy, gz, ax, ay or az\n");
  std::filesystem::remove_all(dir);
}

TEST(AllanCli, AcceptsNPerDecadeTausAndRejectsAnUnknownSelectionAsBadUsage) {
  const std::string dir = TempDir("taus");
  const std::string csv = WriteCsv(dir, 2000, 2);
  const CliRun ok = RunCli("allan " + csv + " --channels gz --taus 4-per-decade --out " + dir + "/a.json", dir);
  ASSERT_EQ(ok.code, 0) << ok.err;
  const auto j = nlohmann::json::parse(Slurp(dir + "/a.json"));
  EXPECT_EQ(j["channels"]["gz"]["tau_s"].size(), 12u);  // m = 1, 2, 3, 6, 10, … 562 (m_max = 999)
  EXPECT_EQ(j["channels"].size(), 1u);
  const CliRun bad = RunCli("allan " + csv + " --taus weekly --out " + dir + "/b.json", dir);
  EXPECT_EQ(bad.code, 2);
  EXPECT_EQ(bad.err, "strapcal allan: invalid tau selection \"weekly\"; expected octave, decade, all or "
                     "<n>-per-decade (n = 1…1000)\n");
  std::filesystem::remove_all(dir);
}
