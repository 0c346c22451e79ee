#include "strapcal/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace strapcal {
double LogGamma(double a) {
  int sign = 0;
  return ::lgamma_r(a, &sign);
}

namespace {

// P by its series (x < a + 1) or Q by its continued fraction (otherwise);
// `lower` says which one was computed.
double GammaSide(double a, double x, bool* lower) {
  const double log_pref = -x + a * std::log(x) - LogGamma(a);
  constexpr double eps = 1e-16;
  constexpr int kMaxTerms = 1000000;
  if (x < a + 1) {
    *lower = true;
    double ap = a, del = 1.0 / a, sum = del;
    for (int n = 0; n < kMaxTerms; ++n) {
      ap += 1;
      del *= x / ap;
      sum += del;
      if (std::abs(del) < std::abs(sum) * eps) break;
    }
    return sum * std::exp(log_pref);
  }
  *lower = false;
  const double fpmin = 1e-300;  // modified Lentz
  double b = x + 1 - a, c = 1 / fpmin, d = 1 / b, h = d;
  for (int i = 1; i < kMaxTerms; ++i) {
    const double an = -i * (i - a);
    b += 2;
    d = an * d + b;
    if (std::abs(d) < fpmin) d = fpmin;
    c = b + an / c;
    if (std::abs(c) < fpmin) c = fpmin;
    d = 1 / d;
    const double del = d * c;
    h *= del;
    if (std::abs(del - 1) < eps) break;
  }
  return std::exp(log_pref) * h;
}

}  // namespace

double RegularizedGammaP(double a, double x) {
  if (!(a > 0) || !(x >= 0)) return std::numeric_limits<double>::quiet_NaN();
  if (x == 0) return 0.0;
  if (std::isinf(x)) return 1.0;
  bool lower = false;
  const double v = GammaSide(a, x, &lower);
  return std::clamp(lower ? v : 1.0 - v, 0.0, 1.0);
}

double RegularizedGammaQ(double a, double x) {
  if (!(a > 0) || !(x >= 0)) return std::numeric_limits<double>::quiet_NaN();
  if (x == 0) return 1.0;
  if (std::isinf(x)) return 0.0;
  bool lower = false;
  const double v = GammaSide(a, x, &lower);
  return std::clamp(lower ? 1.0 - v : v, 0.0, 1.0);
}

double Chi2PValue(double chi2, int dof) {
  if (dof <= 0) return 1.0;
  return RegularizedGammaQ(0.5 * dof, 0.5 * std::max(chi2, 0.0));
}

SeriesStats BatchMeans(std::span<const double> x, std::size_t batches) {
  BatchMeansTwoPass<1> m(batches);
  for (double v : x) m.Add1(BatchMeansTwoPass<1>::Lanes::Constant(v));
  m.EndFirstPass();
  for (double v : x) m.Add2(BatchMeansTwoPass<1>::Lanes::Constant(v));
  return m.Result();
}

}  // namespace strapcal
