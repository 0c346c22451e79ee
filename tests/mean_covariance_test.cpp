// The covariance of the position means across positions (mean_covariance.hpp,
// docs/theory.md §15): closed forms of each process, then against Monte Carlo
// of the simulator's own noise process (white, bias instability, random walk)
// through whole simulated sessions, and the σ the estimators report with it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"
#include "simulated_session.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

using test::McTrials;
using test::SigmaBound;

TEST(MeanCovariance, WhiteNoiseGivesItsDensitySquaredOverTheOverlap) {
  const ChannelNoiseFigures n{2.0, 0.0, 0.0};
  EXPECT_NEAR(WindowMeanCovariance(n, {0, 50}, {0, 50}, 0), 4.0 / 50, 1e-15);
  EXPECT_NEAR(WindowMeanCovariance(n, {0, 50}, {25, 75}, 0), 4.0 * 25 / (50 * 50), 1e-15);
  EXPECT_EQ(WindowMeanCovariance(n, {0, 50}, {60, 90}, 0), 0.0);
}

TEST(MeanCovariance, RandomWalkMeanOverAWindowFromItsStartHasVarianceKSquaredTOverThree) {
  // The mean of W over [0, T]: Var = K² T/3; over [T, 2T] it is K² (T + T/3).
  const ChannelNoiseFigures n{0.0, 0.0, 0.5};
  EXPECT_NEAR(WindowMeanCovariance(n, {0, 30}, {0, 30}, 0), 0.25 * 30 / 3, 1e-12);
  EXPECT_NEAR(WindowMeanCovariance(n, {30, 60}, {30, 60}, 0), 0.25 * (30 + 10), 1e-12);
  // Cov(mean over [0, T], mean over [T, 2T]) = Cov with W(T) plus nothing later: K² T/2.
  EXPECT_NEAR(WindowMeanCovariance(n, {0, 30}, {30, 60}, 0), 0.25 * 15, 1e-12);
}

TEST(MeanCovariance, BiasInstabilityOfOneWindowIsTheSimulatorsWindowSd) {
  // Two independent derivations of the same variance: simulator.hpp's BiasInstabilityWindowSd.
  for (double T : {3.0, 30.0, 300.0, 3000.0}) {
    const double v = WindowMeanCovariance({0.0, 1.0, 0.0}, {0, T}, {0, T}, 0);
    EXPECT_NEAR(std::sqrt(v), BiasInstabilityWindowSd(1.0, T), 1e-9) << T;
  }
}

TEST(MeanCovariance, SessionRelativeCovarianceAnnihilatesTheWeightedMeanOfTheSlowPart) {
  const std::vector<AveragingWindow> w = {{0, 30}, {40, 100}, {110, 140}, {150, 180}};
  const Eigen::MatrixXd C = SessionMeanCovariance({0.0, 1.0, 0.01}, w);
  Eigen::VectorXd lw(4);
  lw << 30, 60, 30, 30;
  lw /= lw.sum();
  EXPECT_NEAR((C * lw).norm(), 0.0, 1e-12 * C.norm());
}

// The means of a simulated session less their noise-free outputs and the
// session bias: the errors the covariance describes (counts), per axis.
struct SessionErrors {
  std::vector<PositionMean> means;
  std::array<Eigen::VectorXd, 3> gyro;
};

SessionErrors Errors(const ImuPreset& imu, const Procedure& proc, const Site& site, const SimulationOptions& so) {
  Recording rec;
  SimulationTruth truth;
  const Session session = Simulate(imu, proc, site, so,
                                   [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                                     rec.t.push_back(t);
                                     rec.gyro.push_back(g);
                                     rec.accel.push_back(a);
                                   },
                                   &truth);
  SessionErrors out;
  out.means = AveragePositions(rec, session, 2.0);
  const int P = static_cast<int>(out.means.size());
  for (int i = 0; i < 3; ++i) out.gyro[i].resize(P);
  for (int p = 0; p < P; ++p) {
    std::size_t step = 0;
    while (step < truth.labels.size() && truth.labels[step] != out.means[p].label) ++step;
    EXPECT_LT(step, truth.labels.size()) << out.means[p].label;
    const Eigen::Matrix3d cbn = truth.c_b_n_true[step];
    const Eigen::Vector3d w_b = cbn.transpose() * site.EarthRateEnu(), f_b = cbn.transpose() * site.SpecificForceEnu();
    const Eigen::Vector3d exact = truth.imu.gyro.Output(w_b, f_b) - truth.imu.gyro.bias + truth.gyro_session_bias;
    for (int i = 0; i < 3; ++i) out.gyro[i](p) = out.means[p].gyro(i) - exact(i);
  }
  return out;
}

TEST(MeanCovariance, MatchesMonteCarloOfTheSimulatorsWhiteBiasInstabilityAndRandomWalk) {
  // Strong slow terms so that the correlation between positions is large.
  ImuPreset imu = MakeImuPreset("nav-fog", 3);
  imu.truth.gyro.white_noise_density.setConstant(0.002 * units::kDegPerSqrtHour);
  imu.truth.gyro.bias_instability.setConstant(0.03 * units::kDegPerHour);
  imu.truth.gyro.random_walk.setConstant(0.002 * units::kDegPerHour);  // per sqrt(s)
  imu.truth.gyro.quantization_counts.setZero();
  const Site site = Site::At(-33.9, 20.0);
  const Procedure proc = ProcedurePreset("best6", site.latitude_deg);
  SimulationOptions so;
  so.rate_hz = 5;
  so.dwell_s = 60;
  const int trials = McTrials(150);
  std::vector<std::array<Eigen::VectorXd, 3>> draws;
  std::vector<PositionMean> means;
  for (int t = 0; t < trials; ++t) {
    so.seed = 500 + t;
    const SessionErrors e = Errors(imu, proc, site, so);
    if (t == 0) means = e.means;
    draws.push_back(e.gyro);
  }
  const MeanCovariance mc = MeanCovarianceFromSpec(means, imu.truth);
  ASSERT_TRUE(mc.Has(Sensor::kGyro));
  const int P = static_cast<int>(means.size());
  // Pooled over the three axes (same figures): n = 3 trials draws per element.
  const double n = 3.0 * trials;
  const int checks = P * (P + 1) / 2;
  const double bound = SigmaBound(checks);
  const Eigen::MatrixXd C = mc.gyro[0];
  int off_diagonal_large = 0;
  for (int p = 0; p < P; ++p)
    for (int q = p; q < P; ++q) {
      double s = 0;
      for (const auto& d : draws)
        for (int i = 0; i < 3; ++i) s += d[i](p) * d[i](q);
      const double emp = s / n;
      // sd of a sample covariance of Gaussians: sqrt((C_pp C_qq + C_pq²)/n).
      const double sd = std::sqrt((C(p, p) * C(q, q) + C(p, q) * C(p, q)) / n);
      EXPECT_LT(std::abs(emp - C(p, q)), bound * sd) << "p " << p << " q " << q << " model " << C(p, q) << " mc " << emp;
      if (p != q && std::abs(C(p, q)) > 0.2 * std::sqrt(C(p, p) * C(q, q))) ++off_diagonal_large;
    }
  EXPECT_GT(off_diagonal_large, 0) << "the test needs correlated positions to mean anything";
}

TEST(MeanCovariance, DwellLimitIsInfiniteForWhiteNoiseAndShrinksWithBiasInstability) {
  TriadModel t;
  t.white_noise_density.setConstant(1.0);
  EXPECT_TRUE(std::isinf(DwellLimit(t)(0)));
  t.bias_instability.setConstant(0.1);
  const double a = DwellLimit(t)(0);
  t.bias_instability.setConstant(0.3);
  const double b = DwellLimit(t)(0);
  EXPECT_TRUE(std::isfinite(a));
  EXPECT_LT(b, a);
}

TEST(MeanCovariance, PositionNoiseWordsRoundTripAndUnknownWordsAreRefused) {
  for (PositionNoise p : {PositionNoise::kCorrelated, PositionNoise::kIndependent})
    EXPECT_EQ(ParsePositionNoise(ToString(p)), p);
  EXPECT_THROW(ParsePositionNoise("white"), UsageError);
}

TEST(MeanCovariance, CheckRefusesAMatrixOfTheWrongSize) {
  std::array<Eigen::MatrixXd, 3> c = {Eigen::MatrixXd::Identity(5, 5), Eigen::MatrixXd::Identity(6, 6),
                                      Eigen::MatrixXd::Identity(6, 6)};
  EXPECT_THROW(CheckMeanCovariance("norm-lm", Sensor::kGyro, c, 6), Error);
  c[0] = Eigen::MatrixXd::Identity(6, 6);
  EXPECT_NO_THROW(CheckMeanCovariance("norm-lm", Sensor::kGyro, c, 6));
}

// rms z of norm-lm with the correlated model over simulated sessions, each
// against the session truth: the short version of bench/correlated_sigma_study.
// `aligned`: the units' misalignment set to 0, and its spread in the prior (to
// isolate another unmodelled term). `over_bound`: the rms of the errors over the
// bound the result reports (bound_sd), when given.
double RmsZ(const std::string& imu_name, const std::string& proc, double dwell, int trials, Sensor sensor,
            const std::string& model, PositionNoise noise, int* values, bool aligned = false,
            double* over_bound = nullptr) {
  const Site site = Site::At(52.2, 80.0);
  CalibrateOptions co;
  co.sensor = sensor == Sensor::kGyro ? SensorChoice::kGyro : SensorChoice::kAccel;
  co.model = model;
  co.position_noise = noise;
  double z2 = 0, e2 = 0;
  *values = 0;
  for (int t = 0; t < trials; ++t) {
    const std::uint64_t seed = 77 + t;
    ImuPreset imu = MakeImuPreset(imu_name, seed);
    if (aligned) {
      imu.truth.gyro.misalignment.setZero();
      imu.truth.accel.misalignment.setZero();
      imu.nominal.gyro.misalignment_sd.setZero();
      imu.nominal.accel.misalignment_sd.setZero();
    }
    SimulationOptions so;
    so.seed = seed;
    so.rate_hz = 5;
    so.dwell_s = dwell;
    Recording rec;
    SimulationTruth truth;
    const Session s = Simulate(imu, ProcedurePreset(proc, site.latitude_deg), site, so,
                               [&](double tt, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                                 rec.t.push_back(tt);
                                 rec.gyro.push_back(g);
                                 rec.accel.push_back(a);
                               },
                               &truth);
    const CalibrationResult r = Calibrate(s, rec, co);
    EXPECT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
    const auto& c = sensor == Sensor::kGyro ? r.gyro : r.accel;
    if (!c) continue;
    // m6 fits no misalignment (it carries it in σ): its K is the truth's own; m9's the triangular one.
    const TriadModel& tt = sensor == Sensor::kGyro ? truth.imu.gyro : truth.imu.accel;
    const TriadModel tm = c->model == "m6" ? tt : TriangularEquivalent(tt);
    const Eigen::Vector3d sb = sensor == Sensor::kGyro ? truth.gyro_session_bias : truth.accel_session_bias;
    if (noise == PositionNoise::kCorrelated || noise == PositionNoise::kPrior)
      EXPECT_EQ(c->bound_sd.size(), c->covariance.rows());
    for (int i = 0; i < 3; ++i) {
      z2 += std::pow((c->scale_factor(i) - tm.scale_factor(i)) / c->scale_factor_sd(i), 2) +
            std::pow((c->bias(i) - sb(i)) / c->bias_sd(i), 2);
      if (over_bound && c->bound_sd.size() >= 6)
        e2 += std::pow((c->scale_factor(i) - tm.scale_factor(i)) / c->bound_sd(i), 2) +
              std::pow((c->bias(i) - sb(i)) / c->bound_sd(3 + i), 2);
      *values += 2;
    }
  }
  if (over_bound) *over_bound = std::sqrt(e2 / std::max(*values, 1));
  return std::sqrt(z2 / std::max(*values, 1));
}

TEST(CorrelatedSigma, NormLMSigmaIsHonestForNavFogGyrosAndAccelerometersOnBest6With300sDwells) {
  const int trials = McTrials(25);
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    int n = 0;
    const double z = RmsZ("nav-fog", "best6", 300, trials, s, "m6", PositionNoise::kCorrelated, &n);
    // rms z² of n unit normals has sd √(2/n); the values within a trial are
    // correlated, so the bound is taken on a third of them.
    const double sd = std::sqrt(2.0 / (n / 3.0)) / 2.0;
    EXPECT_NEAR(z, 1.0, SigmaBound(2) * sd) << ToString(s) << " over " << n << " values";
  }
}

TEST(CorrelatedSigma, MemsAccelerometerSigmaOnBest6CarriesTheSecondOrderTermSixRestsCannotSee) {
  // Six rests cannot see the accelerometers' K2 (m6 leaves it out): each unit's
  // K2 (drawn with the preset's spread) moves the estimate by far more than the
  // noise. The session's nominal gives that spread (second_order_sd), and σ
  // carries it (docs/theory.md §15.9): rms z 1 over units, not about 4. The
  // units are aligned, and the prior says so (no misalignment spread): K2 alone.
  // With the units' misalignment: the test below.
  const int trials = McTrials(25);
  int n = 0;
  const double z =
      RmsZ("mems", "best6", 30, trials, Sensor::kAccel, "m6", PositionNoise::kCorrelated, &n, /*aligned=*/true);
  const double sd = std::sqrt(2.0 / (n / 3.0)) / 2.0;  // as above: a third of the values independent
  std::printf("mems best6 30 s accel m6, aligned units: rms z %.3f over %d values\n", z, n);
  EXPECT_NEAR(z, 1.0, SigmaBound(1) * sd);
}

TEST(CorrelatedSigma, MemsAccelerometerSigmaOnBest6CarriesTheMisalignmentAndTheSecondOrderTermSixRestsCannotSee) {
  // The units as the preset draws them: K2 (spread 1e-4 1/(m/s²)) and a
  // misalignment of 0.3 deg an angle, both left out by m6. On six rests E moves
  // each scale factor by ½ Σ_j E_ji² (a mean σ² of 27 ppm, docs/theory.md §15.9
  // (64)-(65)): the estimate loses that mean and σ carries the rest, from the
  // spreads the session's nominal gives (the preset's, those the units are drawn
  // with). So rms z is 1, and the RMS error over the bound the result reports
  // (the noise's bound with the unseen terms as random effects, (66)) is 1:
  // nothing reaches below it. Before: rms z 1.038 over 2000 trials.
  const int trials = McTrials(40);
  int n = 0;
  double over_bound = 0;
  const double z = RmsZ("mems", "best6", 30, trials, Sensor::kAccel, "m6", PositionNoise::kCorrelated, &n,
                        /*aligned=*/false, &over_bound);
  const double sd = std::sqrt(2.0 / (n / 3.0)) / 2.0;  // as above: a third of the values independent
  std::printf("mems best6 30 s accel m6, misaligned units: rms z %.3f, rms error / bound %.3f over %d values\n", z,
              over_bound, n);
  EXPECT_NEAR(z, 1.0, SigmaBound(2) * sd);
  EXPECT_NEAR(over_bound, 1.0, SigmaBound(2) * sd);
}

// The noise model fitted to the rests of one simulated session (FitRestNoise,
// docs/theory.md §15.7), with the rests' own Allan fit only (no prior).
struct RestFit {
  RestNoiseResult fit;
  ImuModel truth;
};

RestFit FitSession(const std::string& imu_name, const std::string& proc, double dwell, std::uint64_t seed,
                   const Site& site) {
  const ImuPreset imu = MakeImuPreset(imu_name, seed);
  SimulationOptions so;
  so.seed = seed;
  so.rate_hz = 10;
  so.dwell_s = dwell;
  Recording rec;
  SimulationTruth truth;
  const Session s = Simulate(imu, ProcedurePreset(proc, site.latitude_deg), site, so,
                             [&](double tt, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                               rec.t.push_back(tt);
                               rec.gyro.push_back(g);
                               rec.accel.push_back(a);
                             },
                             &truth);
  RestNoiseOptions o;
  o.use = PositionNoise::kRests;
  return {FitRestNoise(rec, AverageSessionWindows(rec, s, 2.0), ImuModel{}, o), truth.imu};
}

TEST(RestNoise, FittedNoiseTermsAreWithinTheirSigmaOfThePresetsTruth) {
  // Every term the rests determine, against the preset's truth (input units
  // times |K|: counts); white noise must be determined on every axis whose
  // DwellLimit is at least 3 s (not the MEMS accelerometers, below). Bias
  // instability is checked where the rests see it (long enough rests, or a
  // noisy IMU); random walk is zero in every preset, so a determined one must
  // be within its σ of 0.
  const Site site = Site::At(-41.3, 30.0);  // away from the default site and the other tests'
  const int seeds = McTrials(2) > 10 ? 10 : McTrials(2);
  struct Check {
    std::string what;
    double z;
  };
  std::vector<Check> checks;
  int bias_instability_seen = 0;
  for (const char* imu : {"nav-fog", "paper-fog", "mems"})
    for (const char* proc : {"best6", "cube24"})
      for (double dwell : {30.0, 300.0})
        for (int k = 0; k < seeds; ++k) {
          const RestFit r = FitSession(imu, proc, dwell, 4200 + k, site);
          for (Sensor sensor : {Sensor::kGyro, Sensor::kAccel}) {
            const TriadNoiseModel& m = r.fit.Of(sensor);
            const TriadModel& t = sensor == Sensor::kGyro ? r.truth.gyro : r.truth.accel;
            for (int i = 0; i < 3; ++i) {
              const ChannelNoiseFigures truth = NoiseInCounts(t, i);
              const std::string what = fmt::format("{} {} {} s seed {} {} {}", imu, proc, dwell, 4200 + k,
                                                   ToString(sensor), "xyz"[i]);
              // Known gap (DISABLED_ test below): where bias instability rises above
              // white noise below 3 s, the fit's flat term misfits the roll-off of
              // strapcal's process there and biases N (MEMS accelerometers: 15 % low);
              // there white noise, the largest part only at the shortest τ, may also
              // miss the 4σ of the rule (docs/theory.md §15.8) and come from the prior.
              const bool white_misfit = DwellLimit(t)(i) < 3.0;
              if (!white_misfit)
                EXPECT_EQ(m.source[0][i], NoiseSource::kRests) << what << ": white noise not determined";
              const double fit[3] = {m.fitted[i].white_noise_density, m.fitted[i].bias_instability,
                                     m.fitted[i].random_walk};
              const double sd[3] = {m.fitted_sd[i].white_noise_density, m.fitted_sd[i].bias_instability,
                                    m.fitted_sd[i].random_walk};
              const double tr[3] = {truth.white_noise_density, truth.bias_instability, truth.random_walk};
              for (int j = 0; j < 3; ++j) {
                if (m.source[j][i] != NoiseSource::kRests || (j == 0 && white_misfit)) continue;
                bias_instability_seen += j == 1;
                checks.push_back({what + " term " + std::to_string(j), (fit[j] - tr[j]) / sd[j]});
              }
            }
          }
        }
  const double bound = SigmaBound(static_cast<int>(checks.size()));
  double z2 = 0;
  for (const Check& c : checks) {
    EXPECT_LT(std::abs(c.z), bound) << c.what;
    z2 += c.z * c.z;
  }
  std::printf("RestNoise: %zu fitted terms, rms z %.3f, bias instability determined %d times\n", checks.size(),
              std::sqrt(z2 / checks.size()), bias_instability_seen);
  EXPECT_GT(bias_instability_seen, 0) << "the test needs rests that see the bias instability";
}

// MEMS accelerometers on 300 s rests, whose bias instability dominates from
// 0.2 s on, where strapcal's process (six Gauss–Markov terms, flat from 3 s)
// is not flat: with a flat B term the fitted white noise was about 15 % low,
// 5-10 σ; the second fit gives B the process's own σ²(τ) (docs/theory.md §15.8).
TEST(RestNoise, WhiteNoiseOfMemsAccelerometersOnLongRestsIsWithinItsSigma) {
  const RestFit r = FitSession("mems", "cube24", 300, 4200, Site::At(-41.3, 30.0));
  for (int i = 0; i < 3; ++i)
    EXPECT_LT(std::abs(r.fit.accel.fitted[i].white_noise_density -
                       NoiseInCounts(r.truth.accel, i).white_noise_density),
              SigmaBound(3) * r.fit.accel.fitted_sd[i].white_noise_density);
}

TEST(RestNoise, EachTermComesFromThePriorOnlyWhereTheRestsDoNotDetermineIt) {
  // nav-fog gyros on 30 s rests: white noise dominates every τ they hold, so
  // the bias instability is the prior's; white noise is the rests'.
  const Site site = Site::At(-41.3, 30.0);
  const ImuPreset imu = MakeImuPreset("nav-fog", 9);
  SimulationOptions so;
  so.seed = 9;
  so.rate_hz = 10;
  so.dwell_s = 30;
  Recording rec;
  SimulationTruth truth;
  const Session s = Simulate(imu, ProcedurePreset("best6", site.latitude_deg), site, so,
                             [&](double tt, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                               rec.t.push_back(tt);
                               rec.gyro.push_back(g);
                               rec.accel.push_back(a);
                             },
                             &truth);
  const std::vector<StaticInterval> rests = AverageSessionWindows(rec, s, 2.0);
  const RestNoiseResult with = FitRestNoise(rec, rests, imu.nominal);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(with.gyro.source[0][i], NoiseSource::kRests);
    // The slow terms the prior gives are the rests' fit and the prior's figure
    // combined (eq. (63)): rests that hardly see B leave it near the prior's.
    const double prior_b = NoiseInCounts(imu.nominal.gyro, i).bias_instability;
    const double fit_b = with.gyro.fitted[i].bias_instability, used_b = with.gyro.figures[i].bias_instability;
    if (with.gyro.source[1][i] == NoiseSource::kRestsAndPrior) {
      EXPECT_GE(used_b, std::min(prior_b, fit_b)) << i;
      EXPECT_LE(used_b, std::max(prior_b, fit_b)) << i;
      EXPECT_NEAR(used_b, prior_b, 0.2 * prior_b) << i << ": fit " << fit_b;
    } else {
      EXPECT_EQ(with.gyro.source[1][i], NoiseSource::kPrior) << i;
      EXPECT_EQ(used_b, prior_b) << i;
    }
    // The prior's random walk is 0: no spread to combine with, the rule of (59).
    EXPECT_NE(with.gyro.source[2][i], NoiseSource::kRestsAndPrior);
  }
  EXPECT_EQ(with.gyro.Source().rfind("rests and prior", 0), 0u) << with.gyro.Source();
  RestNoiseOptions o;
  o.use = PositionNoise::kRests;
  EXPECT_EQ(FitRestNoise(rec, rests, imu.nominal, o).gyro.source[1][0], NoiseSource::kUnresolved);
  o.use = PositionNoise::kPrior;
  EXPECT_EQ(FitRestNoise(rec, rests, imu.nominal, o).gyro.Source(), "prior");
  o.min_value_to_sd = -1;
  EXPECT_THROW(FitRestNoise(rec, rests, imu.nominal, o), UsageError);
  o = RestNoiseOptions{};
  o.prior_relative_sd = 0;
  EXPECT_THROW(FitRestNoise(rec, rests, imu.nominal, o), UsageError);
}

// The accelerometers' bias instability of nav-fog on cube24's 30 s rests is at
// the edge of what the rests resolve: the rule of (59) took it from the rests
// on about 13 % of the axes, those whose draw was high, so the B it used was
// biased up there and σ about 5 % too large (docs/theory.md §15.8). Combined
// with the prior's figure (eq. (63)) on every axis, whatever the draw, the
// variance coefficient c = (0.664 B)² used must not be biased: the mean of
// c_used/c_true − 1 over the axes of many sessions within its bound of
// standard errors (the rule of before: +0.071 ± 0.016 at 60 seeds; (63):
// +0.005 ± 0.004 over 400 seeds, §15.8). The prior is the preset's nominal,
// whose figures are the units' truth.
TEST(RestNoise, BiasInstabilityAtTheEdgeOfWhatTheRestsResolveIsNotBiasedByTheirDraw) {
  const Site site = Site::At(-41.3, 30.0);
  const int seeds = McTrials(60) > 400 ? 400 : McTrials(60);
  std::vector<double> ratio;
  int combined = 0;
  for (int k = 0; k < seeds; ++k) {
    const std::uint64_t seed = 5100 + static_cast<std::uint64_t>(k);
    const ImuPreset imu = MakeImuPreset("nav-fog", seed);
    SimulationOptions so;
    so.seed = seed;
    so.rate_hz = 5;
    so.dwell_s = 30;
    const test::SimulatedSession sim = test::SimulateSession(imu, ProcedurePreset("cube24", site.latitude_deg), site, so);
    const RestNoiseResult fit = FitRestNoise(sim.rec, AverageSessionWindows(sim.rec, sim.session, 2.0), imu.nominal);
    for (int i = 0; i < 3; ++i) {
      const double truth = NoiseInCounts(sim.truth.imu.accel, i).bias_instability;
      const double used = fit.accel.figures[i].bias_instability;
      ratio.push_back(used * used / (truth * truth));
      combined += fit.accel.source[1][i] == NoiseSource::kRestsAndPrior;
    }
  }
  double mean = 0, var = 0;
  for (double r : ratio) mean += r / ratio.size();
  for (double r : ratio) var += (r - mean) * (r - mean) / (ratio.size() - 1);
  const double se = std::sqrt(var / ratio.size());
  std::printf("nav-fog cube24 30 s accel B: mean c_used/c_true %.4f +- %.4f over %zu axes, %d combined\n", mean, se,
              ratio.size(), combined);
  EXPECT_GT(combined, 0) << "the rests must see some of B for the test to mean anything";
  EXPECT_NEAR(mean, 1.0, SigmaBound(1) * se);
}

// Rests that resolve a slow term overrule a datasheet whose figure is off by a
// factor 2 either way (eq. (63): their weight grows as they resolve it). The
// MEMS accelerometers' bias instability dominates their rests from 0.2 s on.
TEST(RestNoise, RestsThatResolveTheBiasInstabilityOverruleADatasheetOffByTwo) {
  const Site site = Site::At(-41.3, 30.0);
  const ImuPreset imu = MakeImuPreset("mems", 5300);
  SimulationOptions so;
  so.seed = 5300;
  so.rate_hz = 10;
  so.dwell_s = 30;
  const test::SimulatedSession sim = test::SimulateSession(imu, ProcedurePreset("cube24", site.latitude_deg), site, so);
  const std::vector<StaticInterval> rests = AverageSessionWindows(sim.rec, sim.session, 2.0);
  const double bound = SigmaBound(6);
  for (double off : {0.5, 2.0}) {
    ImuModel datasheet = imu.nominal;
    datasheet.accel.bias_instability *= off;
    const RestNoiseResult fit = FitRestNoise(sim.rec, rests, datasheet);
    for (int i = 0; i < 3; ++i) {
      const double truth = NoiseInCounts(sim.truth.imu.accel, i).bias_instability;
      const double prior = NoiseInCounts(datasheet.accel, i).bias_instability;
      const double used = fit.accel.figures[i].bias_instability, sd = fit.accel.fitted_sd[i].bias_instability;
      std::printf("mems accel %c, datasheet B x %.1f: B used/truth %.4f, the rests' sd/truth %.4f\n", "xyz"[i], off,
                  used / truth, sd / truth);
      EXPECT_EQ(fit.accel.source[1][i], NoiseSource::kRestsAndPrior) << i;
      EXPECT_LT(std::abs(used - truth), bound * sd) << "x" << off << " axis " << i;
      EXPECT_LT(std::abs(used - truth), std::abs(used - prior)) << "x" << off << " axis " << i;
    }
  }
}

TEST(CorrelatedSigma, SigmaFromTheRestsAloneIsHonestForNavFogAndMemsWithoutAPrior) {
  // The calibration's rms z with the noise model fitted to the rests only
  // (--position-noise rests: the session's nominal noise figures unused).
  const int trials = McTrials(20);
  struct Row {
    const char* imu;
    const char* proc;
    double dwell;
    Sensor sensor;
    const char* model;
  };
  const Row rows[] = {{"nav-fog", "best6", 300, Sensor::kGyro, "m6"},
                      {"nav-fog", "cube24", 30, Sensor::kAccel, "m6"},
                      {"mems", "paper24", 30, Sensor::kAccel, "m12q"}};
  for (const Row& r : rows) {
    int n = 0;
    const double z = RmsZ(r.imu, r.proc, r.dwell, trials, r.sensor, r.model, PositionNoise::kRests, &n);
    const double sd = std::sqrt(2.0 / (n / 3.0)) / 2.0;  // as above: a third of the values independent
    std::printf("rests-only %s %s %g s %s: rms z %.3f over %d values\n", r.imu, r.proc, r.dwell, ToString(r.sensor), z,
                n);
    EXPECT_NEAR(z, 1.0, SigmaBound(static_cast<int>(std::size(rows))) * sd) << r.imu << " " << r.proc << " " << r.dwell;
  }
}

}  // namespace
}  // namespace strapcal
