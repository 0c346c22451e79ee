#pragma once
/// @file trad_stats.hpp
/// Private helpers of the traditional (rate, known-attitude) estimators:
/// the chi-square tail (statistics.hpp) and the batch-means standard error.
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "strapcal/statistics.hpp"

namespace strapcal::trad_detail {

/// P(X > chi2) for X ~ chi-square with `dof` degrees of freedom (1 when dof <= 0).
using strapcal::Chi2PValue;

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
