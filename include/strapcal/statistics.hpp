#pragma once
/// @file statistics.hpp
/// The statistics every estimator shares: the incomplete gamma function and
/// the chi-square tail (model checks, Allan confidence intervals), and the
/// batch-means standard error of a mean (position means, rate-table runs).
#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <span>
#include <vector>

namespace strapcal {

/// log Gamma(a) (1), a > 0, by lgamma_r: std::lgamma writes the global signgam,
/// a data race when several calibrations run at once (batch units, TSan).
double LogGamma(double a);

/// Regularized lower incomplete gamma P(a, x) = gamma(a, x)/Gamma(a) (1), a > 0, x >= 0;
/// NaN outside. Series for x < a + 1, Lentz continued fraction above.
double RegularizedGammaP(double a, double x);
/// Upper Q(a, x) = 1 - P(a, x), computed without cancellation on its own side.
double RegularizedGammaQ(double a, double x);
/// P(X > chi2) for a chi-square variable with `dof` degrees of freedom (1); 1 when dof <= 0.
double Chi2PValue(double chi2, int dof);

/// Mean, sample standard deviation and standard error of the mean of a series
/// (all in the unit of the series).
struct SeriesStats {
  double mean = 0;
  double sd = 0;   ///< of one sample (n - 1 divisor)
  double sem = 0;  ///< of the mean, by batch means
};

/// Mean, sd and the batch-means standard error of x: the scatter of the means
/// of `batches` equal consecutive blocks (the first batches·len samples,
/// len = n / batches) sees noise correlated over a block length, which
/// sd/sqrt(n) would miss. The sem is never less than sd/sqrt(n), so that a
/// chance low scatter of few batch means does not understate it; with fewer
/// than 2 samples per batch it is sd/sqrt(n). Sums run about the first value,
/// so large offsets (counts) cost no precision. n = 0 gives zeros.
SeriesStats BatchMeans(std::span<const double> x, std::size_t batches = 10);

/// BatchMeans of L series of equal length seen twice without keeping them
/// (the six channels of a rest streamed from its file, docs/detect.md#memory):
/// the same sums in the same order, lane by lane, so the same bits. Add1 every
/// sample (the first is the origin), then EndFirstPass, then Add2 the same
/// samples in the same order, then Result(lane). BatchMeans is this with L = 1.
template <int L>
class BatchMeansTwoPass {
 public:
  using Lanes = Eigen::Array<double, L, 1>;
  BatchMeansTwoPass() = default;
  explicit BatchMeansTwoPass(std::size_t batches) : batches_(batches) {}
  void Add1(const Lanes& v) {
    if (n_ == 0) origin_ = v;
    s_ += v - origin_;
    ++n_;
  }
  void EndFirstPass() {
    if (n_ == 0) return;
    dmean_ = s_ / static_cast<double>(n_);  // mean - origin
    if (batches_ >= 2 && n_ / batches_ >= 2) {
      len_ = n_ / batches_;
      bm_.assign(batches_, Lanes::Zero());
    }
  }
  void Add2(const Lanes& v) {
    const Lanes d = v - origin_ - dmean_;
    ss_ += d * d;
    if (b_ < bm_.size()) {
      bm_[b_] += v - origin_;
      if (++k_ == len_) k_ = 0, bm_[b_] /= static_cast<double>(len_), ++b_;
    }
  }
  SeriesStats Result(int lane = 0) const {
    SeriesStats r;
    const std::size_t n = n_;
    if (n == 0) return r;
    r.mean = origin_(lane) + dmean_(lane);
    const double ss = ss_(lane);
    r.sd = std::sqrt(ss / static_cast<double>(n > 1 ? n - 1 : 1));
    const double white = r.sd / std::sqrt(static_cast<double>(n));
    if (bm_.empty()) {
      r.sem = white;
      return r;
    }
    double bmean = 0;
    for (const Lanes& m : bm_) bmean += m(lane);
    const double nb = static_cast<double>(batches_);
    bmean /= nb;
    double bss = 0;
    for (const Lanes& m : bm_) bss += (m(lane) - bmean) * (m(lane) - bmean);
    const double var = bss / (nb - 1);
    r.sem = std::max(std::sqrt(var / nb), white);
    return r;
  }

 private:
  std::size_t batches_ = 10, n_ = 0, len_ = 0, b_ = 0, k_ = 0;
  Lanes origin_ = Lanes::Zero(), s_ = Lanes::Zero(), dmean_ = Lanes::Zero(), ss_ = Lanes::Zero();
  std::vector<Lanes> bm_;  // batch means (sums until each batch ends)
};

}  // namespace strapcal
