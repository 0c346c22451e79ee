// Every reported 1σ checked by Monte Carlo: the scatter of an estimate over
// many noise draws must equal the σ the estimator reports for one draw. The
// bound comes from the trial count (the ratio's own σ is about 1/√(2n)) and
// nσ from the number of checks of the test (test_util.hpp SigmaBound).
// `make test` runs a short version; `make test-long` sets STRAPCAL_MC_TRIALS
// (>= 300) and prints the ratios quoted in docs/testing.md.
//
// Independence: position means are built here from hand-written inputs
// (gravity [0, 0, g], Earth rate Ω[0, cos φ, sin φ] in ENU) and a
// hand-written output model y = K∘((I + E)u) + B, never by the simulator or
// the sensor model under test.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdio>
#include <functional>
#include <vector>

#include "strapcal/allan.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/recording.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

constexpr double kG = 9.80;              // m/s^2, a round local gravity
constexpr double kOmega = 7.2921150e-5;  // rad/s
constexpr double kLatDeg = 30.0;         // cos = √3/2, sin = 1/2

Eigen::Vector3d GravityEnu() { return {0.0, 0.0, kG}; }
Eigen::Vector3d EarthRateEnu() { return kOmega * Eigen::Vector3d(0.0, std::sqrt(3.0) / 2, 0.5); }

// Body-to-ENU attitudes: every axis up and down (6), then the 12 edge and 8
// corner directions of a cube turned about the up direction.
std::vector<Eigen::Matrix3d> Attitudes(int n) {
  std::vector<Eigen::Vector3d> ups;
  for (int a = 0; a < 3; ++a)
    for (int s : {1, -1}) ups.push_back(s * Eigen::Vector3d::Unit(a));
  for (int a = 0; a < 3; ++a)
    for (int s1 : {1, -1})
      for (int s2 : {1, -1}) {
        Eigen::Vector3d v = Eigen::Vector3d::Zero();
        v((a + 1) % 3) = s1;
        v((a + 2) % 3) = s2;
        ups.push_back(v.normalized());
      }
  for (int s = 0; s < 8; ++s)
    ups.push_back(Eigen::Vector3d((s & 1) ? -1 : 1, (s & 2) ? -1 : 1, (s & 4) ? -1 : 1).normalized());
  std::vector<Eigen::Matrix3d> out;
  for (int k = 0; k < n; ++k) {
    // C_b^n with body direction ups[k] pointing up, turned by 37k deg about the vertical.
    const Eigen::Vector3d up_b = ups[k % ups.size()];
    const Eigen::Matrix3d to_up = Eigen::Quaterniond::FromTwoVectors(up_b, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    out.push_back(Eigen::AngleAxisd(0.6458 * k, Eigen::Vector3d::UnitZ()).toRotationMatrix() * to_up);
  }
  return out;
}

struct Truth {
  Eigen::Vector3d K, B;
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Output(const Eigen::Vector3d& u) const {
    return K.cwiseProduct((Eigen::Matrix3d::Identity() + E) * u) + B;
  }
};

const Truth kAccel{{-1869.3, 1922.4, -1984.8}, {-81.6, 9.6, -42.9}};
const Truth kGyro{{2.0e7, -2.1e7, 1.9e7}, {3.1, -1.7, 0.8}};  // counts per rad/s: 1 count ≈ 0.01 deg/h

// One noisy session: means of the hand-made outputs plus Gaussian noise of sem (counts).
std::vector<PositionMean> Means(const std::vector<Eigen::Matrix3d>& att, const Truth& a, double sem_a, const Truth& g,
                                double sem_g, test::Normal& n) {
  std::vector<PositionMean> out;
  for (std::size_t k = 0; k < att.size(); ++k) {
    PositionMean p;
    p.label = "p" + std::to_string(k);
    p.n_samples = 1000;
    p.c_b_n = att[k];
    p.accel = a.Output(att[k].transpose() * GravityEnu()) + sem_a * n.Vec();
    p.gyro = g.Output(att[k].transpose() * EarthRateEnu()) + sem_g * n.Vec();
    p.accel_sem = Eigen::Vector3d::Constant(sem_a);
    p.gyro_sem = Eigen::Vector3d::Constant(sem_g);
    p.accel_sd = p.accel_sem * std::sqrt(1000.0);
    p.gyro_sd = p.gyro_sem * std::sqrt(1000.0);
    out.push_back(p);
  }
  return out;
}

// Per parameter: the estimates and the reported σ over the trials.
struct Scatter {
  std::vector<std::string> names;
  std::vector<std::vector<double>> est, sd;
  void Add(const std::string& name, double e, double s) {
    std::size_t i = 0;
    while (i < names.size() && names[i] != name) ++i;
    if (i == names.size()) names.push_back(name), est.emplace_back(), sd.emplace_back();
    est[i].push_back(e);
    sd[i].push_back(s);
  }
  void Add(const TriadCalibration& c) {
    for (int i = 0; i < 3; ++i) {
      Add("K" + std::to_string(i), c.scale_factor(i), c.scale_factor_sd(i));
      Add("B" + std::to_string(i), c.bias(i), c.bias_sd(i));
    }
    if (c.misalignment && c.misalignment_sd)
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          if ((*c.misalignment_sd)(i, j) > 0) Add("E" + std::to_string(i) + std::to_string(j), (*c.misalignment)(i, j), (*c.misalignment_sd)(i, j));
    if (c.second_order && c.second_order_sd)
      for (int i = 0; i < 3; ++i) Add("K2" + std::to_string(i), (*c.second_order)(i), (*c.second_order_sd)(i));
  }
  // Ratio of the MC scatter to the rms reported σ, per parameter, each within the trial-count bound.
  // `expect`: the ratio the method's claim gives (1, or below 1 where the
  // reported σ is floored at its a-priori value, see FloorRatio).
  void Expect(const std::string& what, double expect = 1.0, double family_alpha = 1e-3) const {
    ASSERT_FALSE(names.empty()) << what;
    const double nsig = test::SigmaBound(static_cast<int>(names.size()), family_alpha);
    for (std::size_t i = 0; i < names.size(); ++i) {
      const int n = static_cast<int>(est[i].size());
      double m = 0, v = 0, r = 0;
      for (int k = 0; k < n; ++k) m += est[i][k] / n;
      for (int k = 0; k < n; ++k) v += (est[i][k] - m) * (est[i][k] - m) / (n - 1), r += sd[i][k] * sd[i][k] / n;
      const double ratio = std::sqrt(v / r);
      std::printf("MC %s %s: scatter/reported sigma = %.3f (n = %d, expected %.3f, bound +-%.3f)\n", what.c_str(),
                  names[i].c_str(), ratio, n, expect, nsig * test::RatioSigma(n));
      EXPECT_NEAR(ratio, expect, nsig * test::RatioSigma(n)) << what << " " << names[i] << " over " << n << " trials";
    }
  }
};

// The LM, tilt-aided and known-attitude methods report σ₀·√max(1, χ²/ν): the
// a-priori σ, inflated when the residual scatter is larger, never deflated.
// When the model is right, the scatter is σ₀ and the ratio scatter/rms(reported)
// is 1/√E[max(1, χ²_ν/ν)], computed here by drawing χ²_ν (not by the code under test).
double FloorRatio(int dof) {
  test::Normal g(1000 + dof);
  const int draws = 50000;
  double m = 0;
  for (int k = 0; k < draws; ++k) {
    double x = 0;
    for (int i = 0; i < dof; ++i) {
      const double z = g();
      x += z * z;
    }
    m += std::max(1.0, x / dof) / draws;
  }
  return 1 / std::sqrt(m);
}

TriadModel PriorOf(const Truth& t, double k_err, double b_err) {
  TriadModel m;
  m.scale_factor = t.K * (1 + k_err);
  m.bias = t.B + Eigen::Vector3d::Constant(b_err);
  return m;
}

// The estimate's error from truth, standardized by its reported σ: mean ~ 0 and rms ~ 1.
void ExpectUnbiased(const Scatter& s, const Truth& t, const std::string& what) {
  const double nsig = test::SigmaBound(6);
  for (int i = 0; i < 3; ++i)
    for (const char* p : {"K", "B"}) {
      const std::string name = p + std::to_string(i);
      std::size_t q = 0;
      while (q < s.names.size() && s.names[q] != name) ++q;
      ASSERT_LT(q, s.names.size());
      const int n = static_cast<int>(s.est[q].size());
      double z = 0;
      for (int k = 0; k < n; ++k) z += (s.est[q][k] - (p[0] == 'K' ? t.K(i) : t.B(i))) / s.sd[q][k] / n;
      EXPECT_NEAR(z, 0.0, nsig / std::sqrt(n)) << what << " mean standardized error of " << name;
    }
}

TEST(SigmaMonteCarlo, NormIterativeSigmaMatchesTheScatterOnSixPositions) {
  // P = 6: no redundancy, the σ comes from the measured noise of the means.
  const int n = test::McTrials(400);
  const auto att = Attitudes(6);
  Scatter s;
  test::Normal g(21);
  for (int k = 0; k < n; ++k) {
    const auto pos = Means(att, kAccel, 0.4, kGyro, 0.5, g);
    const TriadCalibration c = NormIterative(Sensor::kAccel, pos, kG, PriorOf(kAccel, 0.01, 20), {});
    ASSERT_TRUE(c.converged()) << c.message;
    s.Add(c);
  }
  s.Expect("norm-iterative P=6");
  ExpectUnbiased(s, kAccel, "norm-iterative P=6");
}

TEST(SigmaMonteCarlo, NormIterativeSigmaMatchesTheScatterOnEighteenPositions) {
  // P = 18: the σ comes from the residual scatter (P - 6 >= 3).
  const int n = test::McTrials(400);
  const auto att = Attitudes(18);
  Scatter s;
  test::Normal g(22);
  for (int k = 0; k < n; ++k) {
    const auto pos = Means(att, kAccel, 0.4, kGyro, 0.5, g);
    const TriadCalibration c = NormIterative(Sensor::kAccel, pos, kG, PriorOf(kAccel, -0.01, -20), {});
    ASSERT_TRUE(c.converged()) << c.message;
    s.Add(c);
  }
  s.Expect("norm-iterative P=18");
  ExpectUnbiased(s, kAccel, "norm-iterative P=18");
}

void NormLmCase(NormModel model, int positions, std::uint64_t seed) {
  const double expect = FloorRatio(positions - ParameterCount(model));
  const int n = test::McTrials(400);
  const auto att = Attitudes(positions);
  Scatter s;
  test::Normal g(seed);
  NormOptions o;
  o.model = model;
  for (int k = 0; k < n; ++k) {
    const auto pos = Means(att, kAccel, 0.4, kGyro, 0.5, g);
    const TriadCalibration c = NormLM(Sensor::kAccel, pos, kG, PriorOf(kAccel, 0.005, 10), o);
    ASSERT_TRUE(c.converged()) << c.message;
    s.Add(c);
  }
  s.Expect(std::string("norm-lm ") + ToString(model), expect);
  ExpectUnbiased(s, kAccel, std::string("norm-lm ") + ToString(model));
}

TEST(SigmaMonteCarlo, NormLmM6SigmaMatchesTheScatter) { NormLmCase(NormModel::kM6, 18, 31); }
TEST(SigmaMonteCarlo, NormLmM9SigmaMatchesTheScatterMisalignmentIncluded) { NormLmCase(NormModel::kM9, 26, 32); }
TEST(SigmaMonteCarlo, NormLmM12qSigmaMatchesTheScatterSecondOrderIncluded) { NormLmCase(NormModel::kM12q, 26, 33); }

TEST(SigmaMonteCarlo, TiltAidedGyroSigmaMatchesTheScatter) {
  const int n = test::McTrials(400);
  const auto att = Attitudes(18);
  Site site;
  site.latitude_deg = kLatDeg;
  site.gravity_mps2 = kG;
  site.earth_rate_radps = kOmega;
  TriadCalibration accel;
  accel.sensor = Sensor::kAccel;
  accel.scale_factor = kAccel.K;
  accel.bias = kAccel.B;
  accel.status = CalibrationStatus::kConverged;
  Scatter s;
  test::Normal g(41);
  for (int k = 0; k < n; ++k) {
    const auto pos = Means(att, kAccel, 0.01, kGyro, 0.5, g);
    const TriadCalibration c = TiltAidedGyro(pos, accel, site, PriorOf(kGyro, 0.002, 0.5), {});
    ASSERT_TRUE(c.converged()) << c.message;
    s.Add(c);
  }
  s.Expect("tilt-aided", FloorRatio(2 * 18 - 6));
  ExpectUnbiased(s, kGyro, "tilt-aided");
}

TEST(SigmaMonteCarlo, KnownAttitudeSigmaMatchesTheScatterForAccelAndGyro) {
  const int n = test::McTrials(400);
  const auto att = Attitudes(24);
  Site site;
  site.latitude_deg = kLatDeg;
  site.gravity_mps2 = kG;
  site.earth_rate_radps = kOmega;
  Truth a = kAccel;
  a.E << 0, 2e-4, -1e-4, 1.5e-4, 0, 3e-4, -2e-4, 1e-4, 0;
  for (Sensor sensor : {Sensor::kAccel, Sensor::kGyro}) {
    Scatter s;
    test::Normal g(51 + static_cast<int>(sensor));
    KnownAttitudeOptions o;
    o.sensor = sensor;
    for (int k = 0; k < n; ++k) {
      const auto pos = Means(att, a, 0.4, kGyro, 0.5, g);
      const KnownAttitudeResult r = KnownAttitudeCalibrate(pos, site, o);
      ASSERT_TRUE(r.calibration.converged()) << r.calibration.message;
      s.Add(r.calibration);
    }
    s.Expect(std::string("known-attitude ") + ToString(sensor), FloorRatio(24 - 4));  // per axis: B and 3 M
    ExpectUnbiased(s, sensor == Sensor::kAccel ? a : kGyro, std::string("known-attitude ") + ToString(sensor));
  }
}

TEST(SigmaMonteCarlo, PositionMeanStandardErrorMatchesTheScatterOfMeansForWhiteAndCorrelatedNoise) {
  const int n = test::McTrials(400);
  for (double phi : {0.0, 0.8}) {
    Scatter s;
    test::Normal g(61);
    for (int k = 0; k < n; ++k) {
      Recording rec;
      double x = 0;
      for (int i = 0; i < 4000; ++i) {
        x = phi * x + std::sqrt(1 - phi * phi) * g();
        rec.t.push_back(0.01 * i);
        rec.gyro.push_back(Eigen::Vector3d::Constant(100 + 2 * x));
        rec.accel.push_back(Eigen::Vector3d(5 + x, -3 + x, x));
      }
      const PositionMean p = AverageWindow(rec, 0, rec.size());
      s.Add("gyro", p.gyro(0), p.gyro_sem(0));
      s.Add("accel", p.accel(1), p.accel_sem(1));
    }
    // White noise: the SEM is max(batch means, sd/√n), floored like the LM σ;
    // the batch-means part scatters with its few batches, so the floor lifts
    // the rms SEM by a few % (0.93 over 2000 trials). Correlated noise: 1.
    s.Expect("position-mean phi=" + std::to_string(phi), phi == 0.0 ? 0.93 : 1.0);
  }
}

// Allan confidence intervals: the fraction of records whose interval holds
// the true deviation must be the nominal 68.3 % at every τ where the noise
// type under test was identified. Truth = the mean Allan variance over the
// trials (the estimator is unbiased), so it does not depend on the EDF.
void AllanCoverage(const std::string& what, int expect_alpha, const std::function<std::vector<double>(test::Normal&)>& make) {
  const int n = test::McTrials(400);
  std::vector<AllanCurve> curves;
  test::Normal g(71 + expect_alpha);
  AllanOptions o;
  o.sample_rate_hz = 1.0;
  o.fit_terms = false;
  o.num_threads = 1;
  for (int k = 0; k < n; ++k) curves.push_back(Allan(make(g), o));
  const std::size_t ntau = curves[0].tau_s.size();
  int checked = 0;
  std::vector<std::size_t> which;  // the τ where (almost) every record has the noise type under test
  for (std::size_t i = 0; i < ntau; ++i) {
    int typed = 0;
    for (const auto& c : curves) typed += c.noise_alpha[i] == expect_alpha;
    if (typed > 0.9 * n && curves[0].n_clusters[i] >= 64) which.push_back(i);
  }
  ASSERT_GE(which.size(), 3u) << what << ": the noise type was not identified at enough taus";
  const double nominal = 0.682689492137086;
  const double nsig = test::SigmaBound(static_cast<int>(which.size()) + 1);
  std::vector<double> truth(ntau);
  for (std::size_t i : which) {
    double avar = 0;
    for (const auto& c : curves) avar += c.adev[i] * c.adev[i] / n;
    truth[i] = std::sqrt(avar);
  }
  // Per τ: the binomial bound. Then pooled over the τ: each record's covered
  // fraction is one draw (the τ of one record are correlated), so its mean
  // over the records has the σ of their scatter / √n.
  std::vector<double> fraction(n, 0.0);
  for (std::size_t i : which) {
    int in = 0, m = 0;
    for (int k = 0; k < n; ++k) {
      const AllanCurve& c = curves[k];
      if (c.noise_alpha[i] != expect_alpha) continue;
      ++m;
      const bool hit = c.adev_low[i] <= truth[i] && truth[i] <= c.adev_high[i];
      in += hit;
      fraction[k] += hit / static_cast<double>(which.size());
    }
    const double cov = static_cast<double>(in) / m, sd = std::sqrt(nominal * (1 - nominal) / m);
    std::printf("Allan %s tau %g: coverage %.3f (n = %d, nominal %.3f, bound +-%.3f), edf %.3g\n", what.c_str(),
                curves[0].tau_s[i], cov, m, nominal, nsig * sd, curves[0].edf[i]);
    EXPECT_NEAR(cov, nominal, nsig * sd) << what << " tau " << curves[0].tau_s[i];
    ++checked;
  }
  double mean = 0, var = 0;
  for (double f : fraction) mean += f / n;
  for (double f : fraction) var += (f - mean) * (f - mean) / (n - 1);
  // The EDF formulas are approximations: 0.02 of coverage is allowed on top of
  // the trial bound (the flicker formula covers 0.663 over 2000 records; a
  // halved or doubled EDF moves the coverage by 0.15).
  const double model_tolerance = 0.02;
  std::printf("Allan %s pooled over %zu taus: coverage %.3f (nominal %.3f, bound +-%.3f)\n", what.c_str(), which.size(),
              mean, nominal, nsig * std::sqrt(var / n) + model_tolerance);
  EXPECT_NEAR(mean, nominal, nsig * std::sqrt(var / n) + model_tolerance) << what << " pooled";
  EXPECT_GE(checked, 3);
}

TEST(SigmaMonteCarlo, AllanIntervalsCoverTheTrueDeviationForRandomWalkNoise) {
  AllanCoverage("random walk FM", -2, [](test::Normal& g) {
    std::vector<double> y(4096);
    double x = 0;
    for (double& v : y) v = (x += g());
    return y;
  });
}

TEST(SigmaMonteCarlo, AllanIntervalsCoverTheTrueDeviationForFlickerNoise) {
  // Flicker FM as a sum of equal-variance first-order Markov processes, one
  // per octave of correlation time (flat Allan deviation between them).
  AllanCoverage("flicker FM", -1, [](test::Normal& g) {
    const int octaves = 13;
    std::vector<double> state(octaves, 0.0), phi(octaves), q(octaves);
    for (int j = 0; j < octaves; ++j) phi[j] = std::exp(-1.0 / std::pow(2.0, j)), q[j] = std::sqrt(1 - phi[j] * phi[j]);
    for (int j = 0; j < octaves; ++j) state[j] = g();
    std::vector<double> y(8192);
    for (double& v : y) {
      v = 0;
      for (int j = 0; j < octaves; ++j) v += (state[j] = phi[j] * state[j] + q[j] * g());
    }
    return y;
  });
}


TEST(SigmaMonteCarlo, AllanBiasInstabilitySigmaMatchesTheScatter) {
  // Flicker FM (the bank of first-order Markov processes above) plus white
  // noise: B = min σ / 0.664 over the flat range, σ_B = B/√(2 edf) at that τ.
  const int n = test::McTrials(400);
  Scatter s;
  test::Normal g(91);
  AllanOptions o;
  o.sample_rate_hz = 1.0;
  o.num_threads = 1;
  const int octaves = 13;
  for (int k = 0; k < n; ++k) {
    std::vector<double> state(octaves), phi(octaves), q(octaves);
    for (int j = 0; j < octaves; ++j)
      phi[j] = std::exp(-1.0 / std::pow(2.0, j)), q[j] = std::sqrt(1 - phi[j] * phi[j]), state[j] = g();
    std::vector<double> y(1 << 14);
    for (double& v : y) {
      v = 3 * g();
      for (int j = 0; j < octaves; ++j) v += (state[j] = phi[j] * state[j] + q[j] * g());
    }
    const AllanCurve c = Allan(y, o);
    if (std::isfinite(c.terms.bias_instability.sd))
      s.Add("B", c.terms.bias_instability.value, c.terms.bias_instability.sd);
  }
  s.Expect("Allan bias instability");
}

// The covariance of the Allan variances at different τ (AllanVarianceCovariance,
// docs/allan.md "Term uncertainty") against the Monte Carlo covariance of
// σ̂²(τ_i), σ̂²(τ_j) over independent records of white FM plus RW FM. Each MC
// covariance is a mean of products, whose standard error is their scatter/√n
// (no Gaussian assumption): the bound is nσ of that, nσ for the pairs checked.
TEST(SigmaMonteCarlo, AllanVarianceCovarianceAcrossTauMatchesTheScatter) {
  const int n = test::McTrials(400);
  const double rate = 50.0, N = 1e-3, K = 2e-3, dt = 1 / rate;
  const std::size_t len = 1 << 12;
  AllanOptions o;
  o.sample_rate_hz = rate;
  o.num_threads = 1;
  o.fit_terms = false;
  test::Normal g(83);
  std::vector<std::vector<double>> v;  // σ̂² per trial and τ
  std::vector<double> taus;
  for (int k = 0; k < n; ++k) {
    std::vector<double> y(len);
    double rw = 0;
    for (double& x : y) {
      x = N / std::sqrt(dt) * g() + rw;
      rw += K * std::sqrt(dt) * g();
    }
    const AllanCurve c = Allan(y, o);
    taus = c.tau_s;
    std::vector<double> a2;
    for (double a : c.adev) a2.push_back(a * a);
    v.push_back(a2);
  }
  const std::array<double, 5> coef = {0, N * N, 0, K * K / 3, 0};
  const std::vector<std::pair<std::size_t, std::size_t>> pairs = {{0, 0}, {0, 1}, {0, 3}, {2, 3}, {3, 5},
                                                                  {5, 6}, {6, 6}, {6, 8}, {4, 8}};
  const double nsig = test::SigmaBound(static_cast<int>(pairs.size()));
  for (auto [i, j] : pairs) {
    ASSERT_LT(j, taus.size());
    double mi = 0, mj = 0;
    for (const auto& t : v) mi += t[i] / n, mj += t[j] / n;
    double c = 0, c2 = 0;
    for (const auto& t : v) {
      const double p = (t[i] - mi) * (t[j] - mj);
      c += p / n;
      c2 += p * p / n;
    }
    const double se = std::sqrt((c2 - c * c) / n);
    const std::size_t m_i = std::llround(taus[i] / dt), m_j = std::llround(taus[j] / dt);
    const double pred = AllanVarianceCovariance(m_i, m_j, len, dt, coef);
    const double corr = pred / std::sqrt(AllanVarianceCovariance(m_i, m_i, len, dt, coef) *
                                         AllanVarianceCovariance(m_j, m_j, len, dt, coef));
    std::printf("Allan cov m %zu, %zu: MC %.4g +- %.2g, predicted %.4g (correlation %.3f), z %.2f\n", m_i, m_j, c, se,
                pred, corr, (c - pred) / se);
    EXPECT_LT(std::abs(c - pred), nsig * se) << "m " << m_i << ", " << m_j;
  }
}

TEST(SigmaMonteCarlo, AllanWhiteNoiseAndRandomWalkTermSigmaMatchesTheScatter) {
  // White rate noise N plus rate random walk K: the fitted terms' reported σ
  // against their scatter over independent records.
  const int n = test::McTrials(400);
  const double rate = 50.0, N = 1e-3, K = 2e-4, dt = 1 / rate;
  Scatter s;
  test::Normal g(81);
  AllanOptions o;
  o.sample_rate_hz = rate;
  o.num_threads = 1;
  for (int k = 0; k < n; ++k) {
    std::vector<double> y(1 << 15);
    double rw = 0;
    for (double& v : y) {
      v = N / std::sqrt(dt) * g() + rw;
      rw += K * std::sqrt(dt) * g();
    }
    const AllanCurve c = Allan(y, o);
    ASSERT_TRUE(std::isfinite(c.terms.white_noise_density.sd)) << k;
    s.Add("N", c.terms.white_noise_density.value, c.terms.white_noise_density.sd);
    if (std::isfinite(c.terms.random_walk.sd)) s.Add("K", c.terms.random_walk.value, c.terms.random_walk.sd);
  }
  // The σ propagate the points' covariance through the fit (docs/allan.md,
  // "Term uncertainty"), with a term the NNLS keeps near zero (Q or B here, in
  // most records: the noise has none) censored at its bound, not Gaussian.
  // Scatter/σ must be 1 within nσ/√(2(n−1)) on both sides.
  const double nsig = test::SigmaBound(4);  // two ratios, two sides
  for (std::size_t i = 0; i < s.names.size(); ++i) {
    const int m = static_cast<int>(s.est[i].size());
    double mean = 0, v = 0, r = 0;
    for (int k = 0; k < m; ++k) mean += s.est[i][k] / m;
    for (int k = 0; k < m; ++k) v += (s.est[i][k] - mean) * (s.est[i][k] - mean) / (m - 1), r += s.sd[i][k] * s.sd[i][k] / m;
    const double ratio = std::sqrt(v / r), margin = nsig * test::RatioSigma(m);
    std::printf("MC Allan term %s: scatter/reported sigma = %.3f (n = %d, bounds %.3f to %.3f)\n", s.names[i].c_str(),
                ratio, m, 1 - margin, 1 + margin);
    EXPECT_LT(ratio, 1 + margin) << s.names[i] << ": reported sigma too small";
    EXPECT_GT(ratio, 1 - margin) << s.names[i] << ": reported sigma too large";
  }
  EXPECT_EQ(s.names.size(), 2u);
}

}  // namespace
}  // namespace strapcal
