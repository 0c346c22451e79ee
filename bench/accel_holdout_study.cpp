// Out-of-sample accuracy of the accelerometer norm fit on a recording of many
// rests (issue 17): the rests are split in two, each half is fitted and the
// other half is checked the way imu_tk checks itself (the mean of every raw
// sample of each of its intervals, calibrated, | |mean| - g |, RMS over the
// intervals). Two splits: interleaved (even / odd intervals) and in time
// (first / second half), both ways, so a variant cannot win by fitting the
// rests it is judged on. Variants: model m9 or m12q, the rests' SEM weights or
// equal weights, robust reweighting (Huber, Cauchy: IRLS on the norm residual
// over its MAD scale), and longer trimming of the rests' ends.
// Run: build/bench/accel_holdout_study [DIR] [G]
//      (default build/test_data/imu_tk_xsens, G = 9.81744 m/s^2)
#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fmt/format.h>
#include <functional>
#include <string>
#include <vector>

#include "strapcal/error.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/static_detector.hpp"

using namespace strapcal;

namespace {

struct Rest {
  PositionMean mean;
  int group = 0;  // the check interval it lies in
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
      if (check[k].i0 <= mid && mid < check[k].i1) out.push_back({iv.mean, static_cast<int>(k)});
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
                     const std::function<double(double)>& weight) {
  NormOptions no;
  no.model = model;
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
};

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
  const std::vector<Variant> variants = {
      {"m9 (default weights)", NormModel::kM9, 0.25, nullptr},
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
      for (const auto& r : rests)
        if (std::find(groups.begin(), groups.end(), r.group) != groups.end()) m.push_back(r.mean);
      return Fit(m, g, v.model, v.weight);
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
