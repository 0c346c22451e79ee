// Out-of-sample accuracy of the accelerometer norm fit on a recording of many
// rests (issue 17): the rests are split in two, each half is fitted and the
// other half is checked the way imu_tk checks itself (the mean of every raw
// sample of each of its intervals, calibrated, | |mean| - g |, RMS over the
// intervals). Two splits: interleaved (even / odd intervals) and in time
// (first / second half), both ways, so a variant cannot win by fitting the
// rests it is judged on. Variants: model m9 or m12q, the rests' SEM weights or
// equal weights, robust reweighting (Huber, Cauchy: IRLS on the norm residual
// over its MAD scale), longer trimming of the rests' ends, and the error per
// rest beyond its SEM (rest_error_floor.hpp: NormLM's default, fitted when chi2
// rejects the SEM weights).
// First it prints where the rests' scatter beyond their SEM comes from (issue
// 17, step 1): per rest the m9 residual against its SEM; regressions of the
// residuals on time and on attitude (F tests); the check's intervals against
// the calibration's rests; and the error of a rest-long mean in the recording's
// first long rest against the batch-means SEM of the same blocks.
// Run: build/bench/accel_holdout_study [DIR] [G]
//      (default build/test_data/imu_tk_xsens, G = 9.81744 m/s^2)
#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <functional>
#include <string>
#include <vector>

#include "strapcal/error.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/rest_error_floor.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/static_detector.hpp"

using namespace strapcal;

namespace {

struct Rest {
  PositionMean mean;
  int group = 0;  // the check interval it lies in
  StaticInterval interval;
};

// The check's intervals (imu_tk's rule: docs/rotation_integration.md, "like-for-like").
std::vector<StaticInterval> CheckIntervals(const Recording& rec, double g) {
  StaticDetectorOptions o;
  o.init_s = 50;
  o.trim_s = 0;
  o.multipliers = {6};
  o.min_duration_s = 0.99;
  o.reference = g;
  return DetectStatic(rec, o).intervals;
}

std::vector<Rest> FitRests(const Recording& rec, const std::vector<StaticInterval>& check, double g, double trim_s) {
  StaticDetectorOptions o;  // as RotationIntegration.XsensBeatsImuTkOnAccelNormAndGyroResidual
  o.init_s = 50;
  o.reference = g;
  o.trim_s = trim_s;
  std::vector<Rest> out;
  for (const StaticInterval& iv : DetectStatic(rec, o).intervals) {
    const std::size_t mid = (iv.i0 + iv.i1) / 2;
    for (std::size_t k = 0; k < check.size(); ++k)
      if (check[k].i0 <= mid && mid < check[k].i1) out.push_back({iv.mean, static_cast<int>(k), iv});
  }
  return out;
}

double Median(std::vector<double> x) {
  std::nth_element(x.begin(), x.begin() + static_cast<long>(x.size() / 2), x.end());
  return x[x.size() / 2];
}

// Norm fit of `means`, reweighted by `weight(e/s)` (IRLS, s = 1.4826 MAD of
// the norm residuals e) when given.
TriadCalibration Fit(std::vector<PositionMean> means, double g, NormModel model,
                     const std::function<double(double)>& weight, ErrorFloorMode floor = ErrorFloorMode::kOff,
                     const std::array<Eigen::MatrixXd, 3>& covariance = {}) {
  NormOptions no;
  no.model = model;
  no.error_floor.mode = floor;
  no.mean_covariance = covariance;
  no.accept_weak_design = true;  // half the rests of one recording: weak for some terms, solved all the same
  const std::vector<PositionMean> base = means;
  TriadCalibration c = NormLM(Sensor::kAccel, means, g, EllipsoidPrior(Sensor::kAccel, means, g), no);
  if (!c.converged()) std::printf("  (fit on %zu rests: %s)\n", base.size(), c.message.substr(0, 100).c_str());
  if (!weight) return c;
  for (int it = 0; it < 20; ++it) {
    std::vector<double> e, a;
    for (const auto& m : base) e.push_back(CalibratedInput(c, m.accel).norm() - g);
    for (double x : e) a.push_back(std::abs(x));
    const double s = 1.4826 * Median(a);
    for (std::size_t k = 0; k < means.size(); ++k)
      means[k].accel_sem = base[k].accel_sem / std::sqrt(std::max(1e-6, weight(e[k] / s)));
    c = NormLM(Sensor::kAccel, means, g, EllipsoidPrior(Sensor::kAccel, means, g), no);
  }
  return c;
}

// imu_tk's figure over the check intervals in `which`.
double CheckRms(const Recording& rec, const std::vector<StaticInterval>& check, const std::vector<int>& which,
                const TriadCalibration& c, double g) {
  double s2 = 0;
  for (int k : which) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (std::size_t i = check[k].i0; i < check[k].i1; ++i) m += CalibratedInput(c, rec.accel[i]);
    m /= static_cast<double>(check[k].i1 - check[k].i0);
    s2 += std::pow(m.norm() - g, 2);
  }
  return std::sqrt(s2 / static_cast<double>(which.size()));
}

struct Variant {
  std::string name;
  NormModel model;
  double trim_s;
  std::function<double(double)> weight;  // IRLS weight of a residual over its scale; empty: none
  bool equal = false;                    // every rest the same SEM
  ErrorFloorMode floor = ErrorFloorMode::kOff;
  bool correlated = false;  // the noise model fitted to the rests the fit sees (calibrate's default)
};

// F test of the residuals e (equal weights) on the columns of X against none:
// the variance explained, F and its p-value.
void FTest(const char* what, const Eigen::VectorXd& e, const Eigen::MatrixXd& X, int model_dof) {
  const Eigen::VectorXd beta = X.colPivHouseholderQr().solve(e);
  const double rss0 = e.squaredNorm(), rss1 = (e - X * beta).squaredNorm();
  const int k = static_cast<int>(X.cols()), n2 = static_cast<int>(e.size()) - model_dof - k;
  const double F = ((rss0 - rss1) / k) / (rss1 / n2);
  // p of F(k, n2) from the regularized incomplete beta via the chi2 tail is not in statistics.hpp: use
  // the likelihood-ratio chi2 with k dof, n ln(rss0/rss1), which is what an Akaike choice sees.
  const double lr = static_cast<double>(e.size()) * std::log(rss0 / rss1);
  std::printf("  %-44s %2d terms: explains %5.1f %% of the residual variance, F = %5.2f (%d, %d), LR chi2 %5.2f, p = %.3g\n",
              what, k, 100 * (1 - rss1 / rss0), F, k, n2, lr, Chi2PValue(lr, k));
}

// Step 1 of issue 17: what the scatter beyond the SEM is.
void Diagnose(const Recording& rec, const std::vector<StaticInterval>& check, double g) {
  StaticDetectorOptions o;
  o.init_s = 50;
  o.reference = g;
  const std::vector<StaticInterval> rests = DetectStatic(rec, o).intervals;
  std::vector<PositionMean> means;
  for (const auto& iv : rests) means.push_back(iv.mean);
  const TriadCalibration c = Fit(means, g, NormModel::kM9, nullptr);
  const int P = static_cast<int>(means.size());
  Eigen::VectorXd e(P), s(P), t(P), dur(P), echeck(P);
  Eigen::MatrixXd D(P, 3);
  std::printf("\nrests of the calibration (static detector, trim 0.25 s), m9 with SEM weights: chi2 %.1f, %d dof\n",
              c.chi2, c.dof);
  std::printf("%4s %8s %6s %10s %10s %7s %10s %10s  %s\n", "rest", "t (s)", "T (s)", "e (m/s^2)", "SEM", "e/SEM",
              "check e", "chk-fit", "gravity direction (body)");
  for (int p = 0; p < P; ++p) {
    e(p) = c.residuals[p].norm_after;
    s(p) = c.residuals[p].sigma;
    t(p) = 0.5 * (means[p].start_s + means[p].end_s);
    dur(p) = means[p].end_s - means[p].start_s;
    const Eigen::Vector3d u = CalibratedInput(c, means[p].accel);
    D.row(p) = u.normalized().transpose();
    // The check interval holding this rest: its mean over every raw sample, calibrated.
    echeck(p) = std::nan("");
    const std::size_t mid = (rests[p].i0 + rests[p].i1) / 2;
    for (const auto& iv : check)
      if (iv.i0 <= mid && mid < iv.i1) {
        Eigen::Vector3d m = Eigen::Vector3d::Zero();
        for (std::size_t i = iv.i0; i < iv.i1; ++i) m += CalibratedInput(c, rec.accel[i]);
        echeck(p) = (m / static_cast<double>(iv.i1 - iv.i0)).norm() - g;
      }
    std::printf("%4d %8.1f %6.1f %10.6f %10.6f %7.2f %10.6f %10.6f  %+.3f %+.3f %+.3f\n", p, t(p), dur(p), e(p), s(p),
                e(p) / s(p), echeck(p), echeck(p) - e(p), D(p, 0), D(p, 1), D(p, 2));
  }
  const Eigen::VectorXd z = e.cwiseQuotient(s);
  auto rms = [](const Eigen::VectorXd& x) { return std::sqrt(x.squaredNorm() / static_cast<double>(x.size())); };
  std::printf("rms residual %.6f m/s^2; rms SEM %.6f m/s^2 (median %.6f); rms z %.2f\n", rms(e), rms(s),
              [&] { std::vector<double> v(s.data(), s.data() + P); return Median(v); }(), rms(z));
  const int dof = c.dof;
  const double f = SolveErrorFloor(e, s, dof);
  std::printf("error floor (chi2/dof = 1): %.6f +- %.6f m/s^2 (%.0f +- %.0f ug)\n", f, ErrorFloorSd(e, s, f, dof), f / 9.80665e-6,
              ErrorFloorSd(e, s, f, dof) / 9.80665e-6);
  // Where the floor sits: the largest |z| and the chi2 without them.
  std::vector<int> idx(P);
  for (int p = 0; p < P; ++p) idx[p] = p;
  std::sort(idx.begin(), idx.end(), [&](int a, int b) { return std::abs(z(a)) > std::abs(z(b)); });
  double top = 0;
  for (int k = 0; k < 5; ++k) top += z(idx[k]) * z(idx[k]);
  std::printf("the 5 largest |z| (rests %d %d %d %d %d) carry chi2 %.1f of %.1f\n", idx[0], idx[1], idx[2], idx[3], idx[4],
              top, z.squaredNorm());
  // Time: residual against time (drift, warm-up) and against the rest's length.
  std::printf("regressions of the residuals e (equal weights, after m9's %d terms):\n", P - dof);
  Eigen::MatrixXd T1(P, 2);
  T1.col(0) = Eigen::VectorXd::Ones(P);
  T1.col(1) = (t.array() - t.mean()) / (t.maxCoeff() - t.minCoeff());
  FTest("time: offset + linear", e, T1, P - dof);
  Eigen::MatrixXd T2(P, 3);
  T2 << T1, T1.col(1).array().square().matrix();
  FTest("time: offset + linear + quadratic", e, T2, P - dof);
  Eigen::MatrixXd L(P, 1);
  L.col(0) = dur.array().log().matrix() - Eigen::VectorXd::Constant(P, dur.array().log().mean());
  FTest("rest length (log T)", e, L, P - dof);
  // Attitude: degree-2 monomials of the gravity direction (what m9 and the
  // scale factors span: should explain nothing), degree 3 (the per-axis
  // quadratic K2 and cross-axis quadratic terms), and degree 4.
  Eigen::MatrixXd A2(P, 6), A3(P, 10), A4(P, 15);
  for (int p = 0; p < P; ++p) {
    const double x = D(p, 0), y = D(p, 1), w = D(p, 2);
    A2.row(p) << x * x, y * y, w * w, x * y, x * w, y * w;
    A3.row(p) << x * x * x, y * y * y, w * w * w, x * x * y, x * x * w, y * y * x, y * y * w, w * w * x, w * w * y, x * y * w;
    A4.row(p) << x * x * x * x, y * y * y * y, w * w * w * w, x * x * x * y, x * x * x * w, y * y * y * x, y * y * y * w,
        w * w * w * x, w * w * w * y, x * x * y * y, x * x * w * w, y * y * w * w, x * x * y * w, y * y * x * w, w * w * x * y;
  }
  FTest("attitude, degree 2 (m9's span)", e, A2, P - dof);
  FTest("attitude, degree 1 (a bias left: odd)", e, D, P - dof);
  FTest("attitude, degree 3 (quadratic, cross-axis)", e, A3, P - dof);
  Eigen::MatrixXd Q3(P, 3);
  Q3 << A3.col(0), A3.col(1), A3.col(2);
  FTest("attitude, per-axis cubes (m12q's q)", e, Q3, P - dof);
  FTest("attitude, degree 4", e, A4, P - dof);
  // Model-free: rests in the same attitude (gravity within 5 deg of each
  // other) see the same value of every attitude term, so their scatter about
  // their group's mean is per-rest error, whatever model is fitted.
  {
    std::vector<int> group(P, -1);
    int groups = 0;
    for (int p = 0; p < P; ++p) {
      if (group[p] >= 0) continue;
      group[p] = groups;
      for (int q = p + 1; q < P; ++q)
        if (group[q] < 0 && D.row(p).dot(D.row(q)) > std::cos(5 * 3.14159265358979 / 180)) group[q] = groups;
      ++groups;
    }
    double ss = 0, sem2 = 0;
    int n = 0, used = 0;
    for (int k = 0; k < groups; ++k) {
      std::vector<int> m;
      for (int p = 0; p < P; ++p)
        if (group[p] == k) m.push_back(p);
      if (m.size() < 2) continue;
      double mean = 0;
      for (int p : m) mean += e(p) / static_cast<double>(m.size());
      for (int p : m) ss += (e(p) - mean) * (e(p) - mean), sem2 += s(p) * s(p);
      n += static_cast<int>(m.size()) - 1;
      used += static_cast<int>(m.size());
    }
    const double within = std::sqrt(ss / n), sem = std::sqrt(sem2 / used);
    std::printf("same attitude (within 5 deg): %d rests in groups of 2 or more, %d dof: sd of e about the group means "
                "%.6f m/s^2, rms SEM %.6f: per-rest error beyond the SEM %.6f m/s^2 (no model term can fit it)\n",
                used, n, within, sem, std::sqrt(std::max(0.0, within * within - sem * sem)));
    Eigen::VectorXd ang(P - 1), ae(P - 1);
    for (int p = 1; p < P; ++p) {
      ang(p - 1) = std::acos(std::clamp(D.row(p).dot(D.row(p - 1)), -1.0, 1.0));
      ae(p - 1) = std::abs(e(p));
    }
    auto corr = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
      const Eigen::VectorXd x = a.array() - a.mean(), y = b.array() - b.mean();
      return x.dot(y) / std::sqrt(x.squaredNorm() * y.squaredNorm());
    };
    std::printf("lag-1 autocorrelation of e %.2f; correlation of |e| with the angle of the motion before the rest "
                "%.2f (1 sigma of either about %.2f)\n", corr(e.head(P - 1), e.tail(P - 1)), corr(ae, ang),
                1 / std::sqrt(static_cast<double>(P)));
  }
  // Per sensing axis: rests with gravity along one axis (within 25 deg) see that
  // axis's noise in their norm. Their scatter about the axis group's mean,
  // against the flicker floor of that axis from the noise model fitted to the
  // rests (FitRestNoise: kFlickerFactor 0.664 B / |K|, what calibrate's
  // default correlated noise model carries) and the SEM.
  {
    const RestNoiseResult noise = FitRestNoise(rec, rests, ImuModel{});
    for (int i = 0; i < 3; ++i) {
      std::vector<int> m;
      for (int p = 0; p < P; ++p)
        if (std::abs(D(p, i)) > std::cos(25 * 3.14159265358979 / 180)) m.push_back(p);
      if (m.size() < 3) continue;
      double mean = 0, ss = 0, sem2 = 0;
      for (int p : m) mean += e(p) / static_cast<double>(m.size());
      for (int p : m) ss += (e(p) - mean) * (e(p) - mean), sem2 += s(p) * s(p) / static_cast<double>(m.size());
      const double B = noise.accel.figures[static_cast<std::size_t>(i)].bias_instability;
      std::printf("gravity along %c: %2zu rests, sd of e %.6f m/s^2; rms SEM %.6f; flicker floor of the rests' noise "
                  "model (B = %.3f counts) %.6f m/s^2\n", "xyz"[i], m.size(), std::sqrt(ss / (m.size() - 1)),
                  std::sqrt(sem2), B, kFlickerFactor * kBiasInstabilityAdev * B / std::abs(c.scale_factor(i)));
    }
  }
  // The check's intervals against the calibration's rests.
  std::printf("check intervals vs the calibration's rests: rms e %.6f (rests) vs %.6f (check intervals); rms of the "
              "difference %.6f m/s^2\n", rms(e), rms(echeck), rms(echeck - e));
  // Low-frequency noise: in the first long rest (the init window), means of
  // blocks as long as the median rest, their scatter against their own SEM.
  std::vector<double> dv(dur.data(), dur.data() + P);
  const double Tm = Median(dv);
  std::size_t i_end = 0;
  while (i_end < rec.t.size() && rec.t[i_end] - rec.t[0] < 49.0) ++i_end;
  const Eigen::Vector3d dir = CalibratedInput(c, [&] {
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < i_end; ++i) m += rec.accel[i];
    return Eigen::Vector3d(m / static_cast<double>(i_end));
  }()).normalized();
  for (double T : {Tm / 2, Tm, 2 * Tm}) {
    std::vector<double> bm, bsem;
    const std::size_t n = static_cast<std::size_t>(T * 100.0);
    for (std::size_t i0 = 0; i0 + n <= i_end; i0 += n) {
      std::vector<double> radial;
      for (std::size_t i = i0; i < i0 + n; ++i) radial.push_back(CalibratedInput(c, rec.accel[i]).dot(dir));
      const SeriesStats st = BatchMeans(radial);
      bm.push_back(st.mean);
      bsem.push_back(st.sem);
    }
    double mean = 0, v = 0, sem2 = 0;
    for (double x : bm) mean += x / static_cast<double>(bm.size());
    for (double x : bm) v += (x - mean) * (x - mean) / static_cast<double>(bm.size() - 1);
    for (double x : bsem) sem2 += x * x / static_cast<double>(bsem.size());
    std::printf("first 49 s at rest, %zu blocks of %.1f s: sd of the block means %.6f m/s^2, their batch-means SEM %.6f "
                "(excess %.6f)\n", bm.size(), T, std::sqrt(v), std::sqrt(sem2), std::sqrt(std::max(0.0, v - sem2)));
  }
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  const std::string dir = argc > 1 ? argv[1] : "test_data/imu_tk_xsens";
  const double g = argc > 2 ? std::stod(argv[2]) : 9.81744;
  const Recording rec = ReadRecording({dir + "/xsens_acc.mat", dir + "/xsens_gyro.mat"}, ReaderOptions{});
  const std::vector<StaticInterval> check = CheckIntervals(rec, g);
  const int n = static_cast<int>(check.size());
  std::printf("%d check intervals (imu_tk's rule), g = %.5f m/s^2\n", n, g);
  auto huber = [](double z) { return std::abs(z) <= 1.345 ? 1.0 : 1.345 / std::abs(z); };
  auto cauchy = [](double z) { return 1.0 / (1.0 + (z / 2.385) * (z / 2.385)); };
  Diagnose(rec, check, g);
  const std::vector<Variant> variants = {
      {"m9 correlated (default)", NormModel::kM9, 0.25, nullptr, false, ErrorFloorMode::kAuto, true},
      {"m9 SEM weights", NormModel::kM9, 0.25, nullptr},
      {"m9 error floor", NormModel::kM9, 0.25, nullptr, false, ErrorFloorMode::kAuto},
      {"m12q error floor", NormModel::kM12q, 0.25, nullptr, false, ErrorFloorMode::kAuto},
      {"m12q", NormModel::kM12q, 0.25, nullptr},
      {"m9 equal weights", NormModel::kM9, 0.25, nullptr, true},
      {"m9 Huber IRLS", NormModel::kM9, 0.25, huber},
      {"m9 Cauchy IRLS", NormModel::kM9, 0.25, cauchy},
      {"m9 trim 1 s", NormModel::kM9, 1.0, nullptr},
      {"m9 trim 2 s", NormModel::kM9, 2.0, nullptr},
      {"m12q Huber IRLS", NormModel::kM12q, 0.25, huber},
  };
  // Splits: A = even / first half, B = the rest.
  std::vector<std::pair<std::string, std::vector<int>>> splits;
  std::vector<int> even, odd, first, second;
  for (int k = 0; k < n; ++k) (k % 2 ? odd : even).push_back(k), (k < n / 2 ? first : second).push_back(k);
  std::printf("%-22s %10s | %10s %10s %10s | %10s %10s %10s\n", "variant (m/s^2)", "all, in", "even->odd",
              "odd->even", "interl.", "1st->2nd", "2nd->1st", "in time");
  std::setvbuf(stdout, nullptr, _IONBF, 0);
  for (const Variant& v : variants) {
    std::vector<Rest> rests;
    try {
      rests = FitRests(rec, check, g, v.trim_s);
    } catch (const Error& e) {
      std::printf("%-22s detection failed: %.80s\n", v.name.c_str(), e.what());
      continue;
    }
    if (v.equal) {
      std::vector<double> s;
      for (const auto& r : rests) s.push_back(r.mean.accel_sem.norm());
      const double med = Median(s);
      for (auto& r : rests) r.mean.accel_sem = Eigen::Vector3d::Constant(med / std::sqrt(3.0));
    }
    auto fit_on = [&](const std::vector<int>& groups) {
      std::vector<PositionMean> m;
      std::vector<StaticInterval> iv;
      for (const auto& r : rests)
        if (std::find(groups.begin(), groups.end(), r.group) != groups.end()) m.push_back(r.mean), iv.push_back(r.interval);
      std::array<Eigen::MatrixXd, 3> cov;
      if (v.correlated) cov = MeanCovarianceFromNoise(m, FitRestNoise(rec, iv, ImuModel{})).accel;
      return Fit(m, g, v.model, v.weight, v.floor, cov);
    };
    std::vector<int> all(n);
    for (int k = 0; k < n; ++k) all[k] = k;
    const double in = CheckRms(rec, check, all, fit_on(all), g);
    auto both = [&](const std::vector<int>& a, const std::vector<int>& b, double* ab, double* ba) {
      *ab = CheckRms(rec, check, b, fit_on(a), g);
      *ba = CheckRms(rec, check, a, fit_on(b), g);
      // RMS over every interval, each judged by the fit that did not see it.
      return std::sqrt((*ab * *ab * b.size() + *ba * *ba * a.size()) / static_cast<double>(a.size() + b.size()));
    };
    double eo, oe, fs, sf;
    const double inter = both(even, odd, &eo, &oe);
    const double time = both(first, second, &fs, &sf);
    std::printf("%-22s %10.6f | %10.6f %10.6f %10.6f | %10.6f %10.6f %10.6f\n", v.name.c_str(), in, eo, oe, inter, fs,
                sf, time);
  }
  return 0;
}
