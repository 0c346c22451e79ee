#pragma once
// Two reference computations of the overlapping Allan deviation, for the
// benchmark's baselines and the tests' comparisons (not part of the library):
//
// - OldAllanAdev: strapcal's algorithm before the cache-blocked pass (commit
//   4f577a1): the same prefix sum, then one pass over the record per τ,
//   (channel, τ) jobs on std::thread workers. Its summation order is the one
//   the library keeps, so the library must match it bit for bit.
// - NaiveAllanAdev: the straightforward O(N) loop per τ that a numpy or
//   allantools user writes: the phase as a cumulative sum in double, then
//   Σ (x[k+2m] − 2x[k+m] + x[k])² in one double accumulator, one thread.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstddef>
#include <thread>
#include <vector>

namespace strapcal_reference {

// θ_1..θ_N in place (mean removed, running sum in long double), as at 4f577a1.
inline void OldPrefixInPlace(std::vector<double>& y) {
  long double sum = 0;
  for (double v : y) sum += v;
  const long double mean = sum / static_cast<long double>(y.size());
  long double s = 0;
  for (double& v : y) {
    s += static_cast<long double>(v) - mean;
    v = static_cast<double>(s);
  }
}

// Σ_{k=0}^{N−2m} (θ_{k+2m} − 2θ_{k+m} + θ_k)², p[k−1] = θ_k, as at 4f577a1.
inline long double OldSecondDifferenceSumSq(const double* p, std::size_t n, std::size_t m) {
  const double d0 = p[2 * m - 1] - 2.0 * p[m - 1];
  long double total = static_cast<long double>(d0) * d0;
  const std::size_t count = n - 2 * m;
  const double* a = p;
  const double* b = p + m;
  const double* c = p + 2 * m;
  constexpr std::size_t kBlock = 2048;
  for (std::size_t start = 0; start < count; start += kBlock) {
    const std::size_t end = std::min(count, start + kBlock);
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    std::size_t j = start;
    for (; j + 4 <= end; j += 4) {
      const double e0 = c[j] - 2.0 * b[j] + a[j];
      const double e1 = c[j + 1] - 2.0 * b[j + 1] + a[j + 1];
      const double e2 = c[j + 2] - 2.0 * b[j + 2] + a[j + 2];
      const double e3 = c[j + 3] - 2.0 * b[j + 3] + a[j + 3];
      s0 += e0 * e0;
      s1 += e1 * e1;
      s2 += e2 * e2;
      s3 += e3 * e3;
    }
    for (; j < end; ++j) {
      const double e = c[j] - 2.0 * b[j] + a[j];
      s0 += e * e;
    }
    total += static_cast<long double>((s0 + s1) + (s2 + s3));
  }
  return total;
}

// σ(mτ₀) (u) of every channel (consumed) and m, on `threads` workers.
inline std::vector<std::vector<double>> OldAllanAdev(std::vector<std::vector<double>> channels,
                                                     const std::vector<std::size_t>& ms, unsigned threads) {
  const std::size_t nc = channels.size(), nt = ms.size();
  auto parallel = [threads](std::size_t jobs, auto job) {
    std::atomic<std::size_t> next{0};
    auto worker = [&] {
      for (std::size_t i; (i = next.fetch_add(1)) < jobs;) job(i);
    };
    std::vector<std::thread> pool;
    for (unsigned t = 1; t < std::min<std::size_t>(threads, jobs); ++t) pool.emplace_back(worker);
    worker();
    for (auto& t : pool) t.join();
  };
  parallel(nc, [&](std::size_t c) { OldPrefixInPlace(channels[c]); });
  std::vector<std::vector<double>> adev(nc, std::vector<double>(nt));
  parallel(nc * nt, [&](std::size_t job) {
    const std::size_t c = job / nt, i = job % nt, m = ms[i], n = channels[c].size();
    const long double s = OldSecondDifferenceSumSq(channels[c].data(), n, m);
    adev[c][i] = static_cast<double>(std::sqrt(s / (2.0L * m * m * (n + 1 - 2 * m))));
  });
  return adev;
}

// The straightforward loop: double phase, one double accumulator per τ (u).
inline std::vector<double> NaiveAllanAdev(const std::vector<double>& y, const std::vector<std::size_t>& ms) {
  const std::size_t n = y.size();
  std::vector<double> x(n + 1, 0.0);
  for (std::size_t i = 0; i < n; ++i) x[i + 1] = x[i] + y[i];
  std::vector<double> adev;
  for (std::size_t m : ms) {
    double sum = 0;
    for (std::size_t k = 0; k + 2 * m <= n; ++k) {
      const double d = x[k + 2 * m] - 2.0 * x[k + m] + x[k];
      sum += d * d;
    }
    adev.push_back(std::sqrt(sum / (2.0 * double(m) * double(m) * double(n + 1 - 2 * m))));
  }
  return adev;
}

}  // namespace strapcal_reference
