#pragma once
/// @file trad_stats.hpp
/// Private helpers of the traditional (rate, known-attitude) estimators:
/// chi-square tail probability and the batch-means standard error.
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

namespace strapcal::trad_detail {

/// Regularized upper incomplete gamma Q(a, x) (Numerical Recipes gammq).
inline double GammaQ(double a, double x) {
  if (x <= 0.0) return 1.0;
  if (a <= 0.0) return 0.0;
  const double gln = std::lgamma(a);
  if (x < a + 1.0) {  // series for P, then Q = 1 - P
    double ap = a, sum = 1.0 / a, del = sum;
    for (int n = 0; n < 1000; ++n) {
      ap += 1.0;
      del *= x / ap;
      sum += del;
      if (std::fabs(del) < std::fabs(sum) * 1e-15) break;
    }
    return 1.0 - sum * std::exp(-x + a * std::log(x) - gln);
  }
  // Continued fraction for Q (modified Lentz).
  const double fpmin = std::numeric_limits<double>::min() / 1e-15;
  double b = x + 1.0 - a, c = 1.0 / fpmin, d = 1.0 / b, h = d;
  for (int i = 1; i < 1000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::fabs(d) < fpmin) d = fpmin;
    c = b + an / c;
    if (std::fabs(c) < fpmin) c = fpmin;
    d = 1.0 / d;
    const double del = d * c;
    h *= del;
    if (std::fabs(del - 1.0) < 1e-15) break;
  }
  return std::exp(-x + a * std::log(x) - gln) * h;
}

/// P(X > chi2) for X ~ chi-square with `dof` degrees of freedom (1 when dof <= 0).
inline double Chi2PValue(double chi2, int dof) {
  if (dof <= 0) return 1.0;
  return GammaQ(0.5 * dof, 0.5 * chi2);
}

/// Standard error of the mean of x[0..n) by `batches` batch means (same
/// unit as x); falls back to sd/sqrt(n) when there are too few samples per
/// batch. Returns the larger of the batch-means and the white-noise value,
/// so that a chance low scatter of few batch means does not understate it.
inline double BatchMeansSem(const std::vector<double>& x, std::size_t batches) {
  const std::size_t n = x.size();
  if (n < 2) return 0.0;
  double mean = 0.0;
  for (double v : x) mean += v;
  mean /= static_cast<double>(n);
  double ss = 0.0;
  for (double v : x) ss += (v - mean) * (v - mean);
  const double white = std::sqrt(ss / static_cast<double>(n - 1) / static_cast<double>(n));
  if (batches < 2 || n / batches < 2) return white;
  const std::size_t len = n / batches;
  std::vector<double> bm(batches, 0.0);
  for (std::size_t b = 0; b < batches; ++b) {
    double s = 0.0;
    for (std::size_t k = b * len; k < (b + 1) * len; ++k) s += x[k];
    bm[b] = s / static_cast<double>(len);
  }
  double bmean = 0.0;
  for (double v : bm) bmean += v;
  bmean /= static_cast<double>(batches);
  double bss = 0.0;
  for (double v : bm) bss += (v - bmean) * (v - bmean);
  const double batch = std::sqrt(bss / static_cast<double>(batches - 1) / static_cast<double>(batches));
  return batch > white ? batch : white;
}

}  // namespace strapcal::trad_detail
