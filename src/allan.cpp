// Overlapping Allan deviation, EDF confidence intervals and IEEE 952 term fits.
// See include/strapcal/allan.hpp and docs/allan.md.
#include "strapcal/allan.hpp"
#include "strapcal/statistics.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <fmt/format.h>
#include <memory>
#include <mutex>

#include "parallel.hpp"
#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kFlickerFloor = 0.664;  // σ_flat / B = √(2 ln2/π) = 0.6643 (IEEE 952)

// Exponents p of σ²(τ) = Σ c_p τ^p: Q, N, B, K, R.
constexpr int kPowers[5] = {-2, -1, 0, 1, 2};
// σ² coefficient c = kScale · term²: 3Q², N², (0.664B)², K²/3, R²/2.
constexpr double kScale[5] = {3.0, 1.0, kFlickerFloor * kFlickerFloor, 1.0 / 3.0, 0.5};

// ---------------------------------------------------------------- χ² quantile
double NormalQuantile(double p) {
  double lo = -40, hi = 40;
  for (int i = 0; i < 200 && hi - lo > 1e-15; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// ---------------------------------------------------------------- helpers
std::string Num(double v) { return fmt::format("{:.6g}", v); }

// ---------------------------------------------------------------- prefix sums
// Samples y_0..y_{N−1} become θ_1..θ_N in place (in sample units: θ_k = Σ_{i<k} (y_i − ȳ)),
// θ_0 = 0 implied. The mean is removed first (it does not change σ) so that θ
// stays small; running sums are kept in long double and rounded to double once
// per element. The record is cut into segments of kSegment samples, fixed so
// that the bits do not depend on the thread count. Pass 1 sums each segment's
// y − c about a pilot c (the mean of the first segment, so these sums stay
// small), which gives the mean and θ where each segment starts; pass 2 carries
// θ through each segment from there. kChains segments run interleaved in one
// loop: independent long double chains, not one chain waiting on each addition.
constexpr std::size_t kSegment = std::size_t{1} << 16;  // samples
constexpr std::size_t kChains = 4;                      // segments per job

std::size_t SegmentCount(std::size_t n) { return (n + kSegment - 1) / kSegment; }

// Σ (y_i − c) over each segment s0 … s0 + count − 1 (long double, in sample order).
void SegmentSums(const double* y, std::size_t n, std::size_t s0, std::size_t count, long double c,
                 long double* out) {
  if (count == kChains && (s0 + kChains) * kSegment <= n) {
    const double* p = y + s0 * kSegment;
    long double a0 = 0, a1 = 0, a2 = 0, a3 = 0;
    for (std::size_t i = 0; i < kSegment; ++i) {
      a0 += p[i] - c;
      a1 += p[i + kSegment] - c;
      a2 += p[i + 2 * kSegment] - c;
      a3 += p[i + 3 * kSegment] - c;
    }
    out[0] = a0, out[1] = a1, out[2] = a2, out[3] = a3;
    return;
  }
  for (std::size_t q = 0; q < count; ++q) {
    long double a = 0;
    for (std::size_t i = (s0 + q) * kSegment, end = std::min(n, i + kSegment); i < end; ++i) a += y[i] - c;
    out[q] = a;
  }
}

// θ through segments s0 … s0 + count − 1 from their start values.
void SegmentPrefix(double* y, std::size_t n, std::size_t s0, std::size_t count, long double mean,
                   const long double* start) {
  if (count == kChains && (s0 + kChains) * kSegment <= n) {
    double* p = y + s0 * kSegment;
    long double t0 = start[0], t1 = start[1], t2 = start[2], t3 = start[3];
    for (std::size_t i = 0; i < kSegment; ++i) {
      t0 += p[i] - mean;
      p[i] = static_cast<double>(t0);
      t1 += p[i + kSegment] - mean;
      p[i + kSegment] = static_cast<double>(t1);
      t2 += p[i + 2 * kSegment] - mean;
      p[i + 2 * kSegment] = static_cast<double>(t2);
      t3 += p[i + 3 * kSegment] - mean;
      p[i + 3 * kSegment] = static_cast<double>(t3);
    }
    return;
  }
  for (std::size_t q = 0; q < count; ++q) {
    long double t = start[q];
    for (std::size_t i = (s0 + q) * kSegment, end = std::min(n, i + kSegment); i < end; ++i) {
      t += y[i] - mean;
      y[i] = static_cast<double>(t);
    }
  }
}

// Prefix sums of every channel with (channel, kChains segments) jobs.
// Throws Error naming the channel and index of the first non-finite sample.
template <class Report>
void PrefixSums(std::vector<AllanInput>& channels, std::size_t n, int threads, Report report) {
  const std::size_t nc = channels.size(), segments = SegmentCount(n), groups = (segments + kChains - 1) / kChains;
  std::vector<long double> pilot(nc), mean(nc), sums(nc * segments);
  for (std::size_t c = 0; c < nc; ++c) {
    long double a = 0;
    for (std::size_t i = 0; i < std::min(n, kSegment); ++i) a += channels[c].samples[i];
    pilot[c] = std::isfinite(a) ? a / static_cast<long double>(std::min(n, kSegment)) : 0.0L;
  }
  ParallelFor(nc * groups, ThreadCount(threads, nc * groups), [&](std::size_t job) {
    const std::size_t c = job / groups, s0 = job % groups * kChains, count = std::min(kChains, segments - s0);
    const std::vector<double>& y = channels[c].samples;
    long double* out = sums.data() + c * segments + s0;
    SegmentSums(y.data(), n, s0, count, pilot[c], out);
    for (std::size_t q = 0; q < count; ++q) {
      if (std::isfinite(out[q])) continue;  // a long double sum of doubles cannot overflow
      for (std::size_t i = (s0 + q) * kSegment; i < n; ++i)
        if (!std::isfinite(y[i]))
          throw Error(fmt::format("channel {}: sample {} is not finite ({})", channels[c].name, i, y[i]));
    }
  });
  // θ at each segment start: Σ over the earlier segments of (sum − length·(ȳ − c)).
  std::vector<long double> start(nc * segments);
  for (std::size_t c = 0; c < nc; ++c) {
    long double total = 0;
    for (std::size_t s = 0; s < segments; ++s) total += sums[c * segments + s];
    const long double shift = total / static_cast<long double>(n);  // ȳ − c
    mean[c] = pilot[c] + shift;
    long double theta = 0;
    for (std::size_t s = 0; s < segments; ++s) {
      start[c * segments + s] = theta;
      const std::size_t length = std::min(n, (s + 1) * kSegment) - s * kSegment;
      theta += sums[c * segments + s] - static_cast<long double>(length) * shift;
    }
  }
  ParallelFor(nc * groups, ThreadCount(threads, nc * groups), [&](std::size_t job) {
    const std::size_t c = job / groups, s0 = job % groups * kChains, count = std::min(kChains, segments - s0);
    SegmentPrefix(channels[c].samples.data(), n, s0, count, mean[c], start.data() + c * segments + s0);
    report(std::min(n, (s0 + count) * kSegment) - s0 * kSegment);
  });
}

// ---------------------------------------------------------------- second differences
// S(m) = Σ_{k=0}^{N−2m} (θ_{k+2m} − 2θ_{k+m} + θ_k)² with p[k−1] = θ_k (k ≥ 1).
//
// Summation order (fixed, so that the result depends neither on how the work is
// cut into tiles, τ groups or threads nor on the machine's vector width): the
// term k = 0 first, then terms j = k − 1 = 0 … N − 2m − 1 in blocks of
// kSumBlock; within a block term j goes to double accumulator j mod 8 and the
// block's sum is ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7)); the block
// sums are added in long double in block order. Rounding error: about 2048/8
// additions in double, then long double, per τ.
//
// Speed: one pass over the record serves every τ. A work item is a tile of
// kTileBlocks blocks; for each block all τ of the sweep are summed while θ of
// the block is in cache (L1/L2 for θ_k and the short strides; only the long
// strides θ_{k+m}, θ_{k+2m} of the largest τ come from further out). Four τ
// share each load of θ_k and give four independent accumulator chains, so the
// loop is bound by the arithmetic, not by the latency of the additions.
constexpr std::size_t kSumBlock = 2048;   // terms per double block sum (precision)
constexpr std::size_t kTileBlocks = 32;   // blocks per work item: 64 Ki terms, 512 KiB of θ
constexpr std::size_t kSweepTaus = 32;    // τ per sweep: the block sums kept are N/8 bytes a channel

// Eight doubles as one value; element-wise IEEE operations (the GCC/Clang
// vector extension compiles them to SSE2 pairs, AVX2 or AVX-512 registers: the
// same roundings on every machine, so the same bits).
typedef double Double8 __attribute__((vector_size(64)));

// Block [start, end) of one τ in the reference order, one term at a time
// (used for the last, partial block of each τ).
double BlockSumScalar(const double* p, std::size_t m, std::size_t start, std::size_t end) {
  const double* a = p;
  const double* b = p + m;
  const double* c = p + 2 * m;
  double s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  std::size_t j = start;
  for (; j + 8 <= end; j += 8)
    for (int l = 0; l < 8; ++l) {
      const double e = c[j + l] - 2.0 * b[j + l] + a[j + l];
      s[l] += e * e;
    }
  for (; j < end; ++j) {
    const double e = c[j] - 2.0 * b[j] + a[j];
    s[0] += e * e;
  }
  return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

// The full block starting at term `start` of G τ at once: out[g] = its block sum
// for stride m[g]. Lane l of acc[g] is accumulator l of the reference order.
template <int G>
[[gnu::always_inline]] inline void BlockSumsFull(const double* p, const std::size_t* m, std::size_t start,
                                                 double* out) {
  Double8 acc[G];
  const double* b[G];
  const double* c[G];
  const double* a = p + start;
  for (int g = 0; g < G; ++g) {
    acc[g] = Double8{0, 0, 0, 0, 0, 0, 0, 0};
    b[g] = a + m[g];
    c[g] = a + 2 * m[g];
  }
  for (std::size_t j = 0; j < kSumBlock; j += 8) {
    Double8 av;
    __builtin_memcpy(&av, a + j, sizeof av);
    for (int g = 0; g < G; ++g) {
      Double8 bv, cv;
      __builtin_memcpy(&bv, b[g] + j, sizeof bv);
      __builtin_memcpy(&cv, c[g] + j, sizeof cv);
      const Double8 e = (cv - 2.0 * bv) + av;
      acc[g] += e * e;
    }
  }
  for (int g = 0; g < G; ++g)
    out[g] = ((acc[g][0] + acc[g][1]) + (acc[g][2] + acc[g][3])) + ((acc[g][4] + acc[g][5]) + (acc[g][6] + acc[g][7]));
}

// Block sums of blocks [b0, b1) for the τ of one sweep: m ascending (so their
// term counts N − 2m descend), block b of τ i written to sums[i * stride + b].
struct Tile {
  const double* p;
  std::size_t n;
  const std::size_t* m;
  std::size_t taus;
  std::size_t b0, b1;
  double* sums;
  std::size_t stride;
};

[[gnu::always_inline]] inline void TileSums(const Tile& t) {
  double out[4];
  for (std::size_t blk = t.b0; blk < t.b1; ++blk) {
    const std::size_t start = blk * kSumBlock, end = start + kSumBlock;
    std::size_t full = 0;  // τ 0 … full − 1 have the whole block
    while (full < t.taus && t.n - 2 * t.m[full] >= end) ++full;
    std::size_t i = 0;
    for (; i + 4 <= full; i += 4) {
      BlockSumsFull<4>(t.p, t.m + i, start, out);
      for (int g = 0; g < 4; ++g) t.sums[(i + g) * t.stride + blk] = out[g];
    }
    switch (full - i) {
      case 3: BlockSumsFull<3>(t.p, t.m + i, start, out); break;
      case 2: BlockSumsFull<2>(t.p, t.m + i, start, out); break;
      case 1: BlockSumsFull<1>(t.p, t.m + i, start, out); break;
      default: break;
    }
    for (std::size_t g = 0; i + g < full; ++g) t.sums[(i + g) * t.stride + blk] = out[g];
    for (i = full; i < t.taus; ++i) {  // a partial last block, or none
      const std::size_t count = t.n - 2 * t.m[i];
      if (count <= start) break;
      t.sums[i * t.stride + blk] = BlockSumScalar(t.p, t.m[i], start, count);
    }
  }
}

// The same code for wider registers; no FMA, so every operation rounds as in the baseline.
void TileSumsBaseline(const Tile& t) { TileSums(t); }
[[gnu::target("avx2")]] void TileSumsAvx2(const Tile& t) { TileSums(t); }
[[gnu::target("avx512f")]] void TileSumsAvx512(const Tile& t) { TileSums(t); }

void RunTile(const Tile& t) {
  static const int isa = __builtin_cpu_supports("avx512f") ? 2 : __builtin_cpu_supports("avx2") ? 1 : 0;
  switch (isa) {
    case 2: TileSumsAvx512(t); break;
    case 1: TileSumsAvx2(t); break;
    default: TileSumsBaseline(t); break;
  }
}

int AlphaFromSlope(double slope) {  // slope of log σ vs log τ
  if (slope < -0.75) return 2;      // white PM: quantization
  if (slope < -0.25) return 0;      // white FM: angle/velocity random walk
  if (slope < 0.25) return -1;      // flicker FM: bias instability
  return -2;                        // random walk FM: rate random walk (and ramp)
}

// Noise type at each τ from the local slope of the measured curve (neighbours ±1).
std::vector<int> AlphaFromCurve(const AllanCurve& c) {
  const std::size_t n = c.tau_s.size();
  std::vector<int> alpha(n, 0);
  if (n < 2) return alpha;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t lo = i == 0 ? 0 : i - 1, hi = i + 1 == n ? i : i + 1;
    const double s = std::log(c.adev[hi] / c.adev[lo]) / std::log(c.tau_s[hi] / c.tau_s[lo]);
    alpha[i] = std::isfinite(s) ? AlphaFromSlope(s) : 0;
  }
  return alpha;
}

// The chi-square interval of every point from its EDF, edf_at(i).
template <class EdfAt>
void FillIntervals(AllanCurve& c, double confidence, EdfAt edf_at) {
  const double p_lo = 0.5 * (1 - confidence), p_hi = 1 - p_lo;
  const std::size_t n = c.tau_s.size();
  c.edf.assign(n, kNaN);
  c.adev_low.assign(n, kNaN);
  c.adev_high.assign(n, kNaN);
  // The quantiles of the last EDFs asked for: the second pass of FitTermsTwice
  // and the axes of one triad ask for most of them again (a pure function).
  struct Quantiles {
    double p_lo, p_hi, edf, lo, hi;
  };
  thread_local std::vector<Quantiles> seen;
  for (std::size_t i = 0; i < n; ++i) {
    const double edf = edf_at(i);
    c.edf[i] = edf;
    auto it = std::find_if(seen.begin(), seen.end(),
                           [&](const Quantiles& q) { return q.edf == edf && q.p_lo == p_lo && q.p_hi == p_hi; });
    if (it == seen.end()) {
      if (seen.size() >= 256) seen.erase(seen.begin());
      seen.push_back({p_lo, p_hi, edf, ChiSquareQuantile(p_lo, edf), ChiSquareQuantile(p_hi, edf)});
      it = seen.end() - 1;
    }
    c.adev_low[i] = c.adev[i] * std::sqrt(edf / it->hi);
    c.adev_high[i] = c.adev[i] * std::sqrt(edf / it->lo);
  }
}

void FillConfidence(AllanCurve& c, std::size_t n_samples, double confidence) {
  FillIntervals(c, confidence, [&](std::size_t i) {
    const std::size_t m = (n_samples + 1 - c.n_clusters[i]) / 2;
    return AllanEdf(n_samples + 1, m, c.noise_alpha[i]);
  });
}

std::string TermUnit(const std::string& u, int power) {
  const bool rad = u == "rad/s", acc = u == "m/s^2";
  switch (power) {
    case -2: return rad ? "rad" : acc ? "m/s" : u + "*s";
    case -1: return u + "/sqrt(Hz)";
    case 0: return u;
    case 1: return rad ? "rad/s/sqrt(s)" : acc ? "m/s^2/sqrt(s)" : u + "/sqrt(s)";
    default: return rad ? "rad/s^2" : acc ? "m/s^3" : u + "/s";
  }
}

}  // namespace

// ---------------------------------------------------------------- public helpers
std::string ToString(TauSelection s) {
  switch (s) {
    case TauSelection::kOctave: return "octave";
    case TauSelection::kDecade: return "decade";
    case TauSelection::kAll: return "all";
    case TauSelection::kPerDecade: return "per-decade";
    case TauSelection::kList: return "list";
  }
  return "?";
}

TauSelection ParseTauSelection(const std::string& text, int* per_decade) {
  if (text == "octave") return TauSelection::kOctave;
  if (text == "decade") return TauSelection::kDecade;
  if (text == "all") return TauSelection::kAll;
  const std::string suffix = "-per-decade";
  if (text.size() > suffix.size() && text.ends_with(suffix)) {
    const std::string num = text.substr(0, text.size() - suffix.size());
    int n = 0;
    bool ok = !num.empty() && num.size() <= 4 && std::all_of(num.begin(), num.end(), [](unsigned char ch) { return std::isdigit(ch) != 0; });
    if (ok) n = std::stoi(num);
    if (ok && n >= 1 && n <= 1000) {
      if (per_decade) *per_decade = n;
      return TauSelection::kPerDecade;
    }
  }
  throw UsageError(fmt::format("invalid tau selection \"{}\"; expected octave, decade, all or <n>-per-decade (n = 1…1000)", text));
}

std::string AllanOptions::Validate() const {
  if (!(sample_rate_hz > 0) || !std::isfinite(sample_rate_hz))
    return fmt::format("invalid option: sample_rate_hz = {} (Hz); expected > 0", Num(sample_rate_hz));
  if (taus == TauSelection::kPerDecade && (taus_per_decade < 1 || taus_per_decade > 1000))
    return fmt::format("invalid option: taus_per_decade = {} (1/decade); expected 1…1000", taus_per_decade);
  if (taus == TauSelection::kList) {
    if (tau_list_s.empty()) return "invalid option: tau_list_s is empty (s); expected at least one tau";
    for (double t : tau_list_s)
      if (!(t > 0) || !std::isfinite(t))
        return fmt::format("invalid option: tau_list_s contains {} (s); expected > 0", Num(t));
  }
  if (!(tau_max_s > 0)) return fmt::format("invalid option: tau_max_s = {} (s); expected > 0", Num(tau_max_s));
  if (!(confidence > 0 && confidence < 1))
    return fmt::format("invalid option: confidence = {} (1); expected in (0, 1)", Num(confidence));
  if (num_threads < 0) return fmt::format("invalid option: num_threads = {}; expected >= 0", num_threads);
  return "";
}

std::vector<std::size_t> AllanAveragingFactors(std::size_t n, const AllanOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw Error(e);
  const double tau0 = 1.0 / o.sample_rate_hz;
  if (n < 3)
    throw Error(fmt::format("record too short: {} samples; need at least 3 for an Allan deviation", n));
  const std::size_t m_limit = (n - 1) / 2;  // at least 2 overlapping second differences
  auto too_short = [&](double tau) {
    return Error(fmt::format(
        "record too short for tau = {} s: {} samples at {} Hz ({} s) allow tau <= {} s", Num(tau), n,
        Num(o.sample_rate_hz), Num(n * tau0), Num(m_limit * tau0)));
  };
  std::vector<std::size_t> ms;
  if (o.taus == TauSelection::kList) {
    for (double t : o.tau_list_s) {
      const double mr = std::round(t / tau0);
      if (mr > static_cast<double>(m_limit)) throw too_short(t);
      ms.push_back(static_cast<std::size_t>(std::max(1.0, mr)));
    }
  } else {
    std::size_t m_max = m_limit;
    if (std::isfinite(o.tau_max_s)) {
      const double mr = std::floor(o.tau_max_s / tau0 + 1e-9);
      if (mr > static_cast<double>(m_limit)) throw too_short(o.tau_max_s);
      if (mr < 1) throw Error(fmt::format("invalid option: tau_max_s = {} (s); expected >= the sample interval {} s",
                                          Num(o.tau_max_s), Num(tau0)));
      m_max = static_cast<std::size_t>(mr);
    }
    switch (o.taus) {
      case TauSelection::kOctave:
        for (std::size_t m = 1; m <= m_max; m *= 2) ms.push_back(m);
        break;
      case TauSelection::kDecade:
        for (std::size_t d = 1; d <= m_max; d *= 10)
          for (std::size_t f : {1, 2, 4})
            if (d * f <= m_max) ms.push_back(d * f);
        break;
      case TauSelection::kAll:
        // Σ_m (N − 2m) operations: refuse the hours-long runs users report from linear τ grids.
        if (static_cast<double>(m_max) * static_cast<double>(n) > 1e11)
          throw Error(fmt::format("tau selection all on {} samples needs about {:.2g} operations; use octave, "
                                  "decade, <n>-per-decade or a smaller tau_max_s",
                                  n, static_cast<double>(m_max) * static_cast<double>(n)));
        for (std::size_t m = 1; m <= m_max; ++m) ms.push_back(m);
        break;
      case TauSelection::kPerDecade: {
        const double decades = std::log10(static_cast<double>(m_max));
        const int steps = static_cast<int>(std::floor(decades * o.taus_per_decade + 1e-9));
        for (int k = 0; k <= steps; ++k)
          ms.push_back(static_cast<std::size_t>(std::llround(std::pow(10.0, k / double(o.taus_per_decade)))));
        break;
      }
      case TauSelection::kList: break;
    }
  }
  std::sort(ms.begin(), ms.end());
  ms.erase(std::unique(ms.begin(), ms.end()), ms.end());
  return ms;
}

double AllanEdf(std::size_t n_phase, std::size_t m_in, int alpha) {
  const double N = static_cast<double>(n_phase), m = static_cast<double>(m_in);
  double edf;
  switch (alpha) {
    case 2: edf = (N + 1) * (N - 2 * m) / (2 * (N - m)); break;
    case 1: edf = std::exp(std::sqrt(std::log((N - 1) / (2 * m)) * std::log((2 * m + 1) * (N - 1) / 4))); break;
    case 0: edf = (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m * m / (4 * m * m + 5)); break;
    case -1:
      edf = m_in == 1 ? 2 * (N - 2) * (N - 2) / (2.3 * N - 4.9) : 5 * N * N / (4 * m * (N + 3 * m));
      break;
    default:
      edf = (N - 2) / (m * (N - 3) * (N - 3)) * ((N - 1) * (N - 1) - 3 * m * (N - 1) + 4 * m * m);
      break;
  }
  return std::isfinite(edf) ? std::max(1.0, edf) : 1.0;
}

double ChiSquareQuantile(double p, double dof) {
  if (!(p > 0 && p < 1) || !(dof > 0)) return kNaN;
  const double a = 0.5 * dof;
  const double log_gamma_a = LogGamma(a);  // never std::lgamma (statistics.hpp)
  // Wilson–Hilferty start, then safeguarded Newton on P(a, x/2) = p.
  const double z = NormalQuantile(p), h = 2.0 / (9.0 * dof);
  double x = dof * std::pow(std::max(1e-3, 1 - h + z * std::sqrt(h)), 3);
  double lo = 0, hi = std::max(2 * x, dof + 40 * std::sqrt(2 * dof) + 100);
  while (RegularizedGammaP(a, 0.5 * hi) < p) hi *= 2;
  for (int it = 0; it < 200; ++it) {
    const double f = RegularizedGammaP(a, 0.5 * x) - p;
    (f < 0 ? lo : hi) = x;
    const double log_pdf = (a - 1) * std::log(0.5 * x) - 0.5 * x - log_gamma_a - std::log(2.0);
    double next = x - f / std::exp(log_pdf);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::fabs(next - x) <= 1e-14 * x || hi - lo <= 1e-15 * hi) return next;
    x = next;
  }
  return x;
}

// ---------------------------------------------------------------- covariance of the Allan variances
// The term σ need the covariance of σ̂²(τ_i) and σ̂²(τ_j): overlapping
// estimates at different τ share samples (docs/allan.md, "Term uncertainty").
// With d_k(m) = θ_{k+2m} − 2θ_{k+m} + θ_k and σ̂²(m) = Σ_k d_k² / (2τ²M) over
// M = N + 1 − 2m terms, Gaussian noise gives (Isserlis)
//   Cov(σ̂²_i, σ̂²_j) = 2 Σ_h N(h) R(h)² / (4 τ_i² τ_j² M_i M_j),
// R(h) = Cov(d_k(m_i), d_{k+h}(m_j)), N(h) the number of pairs (k, k + h).
// A second difference annihilates polynomials of degree ≤ 1 in time, so R is
// the double second difference of the phase's generalized covariance g:
// R(h) = Σ_ab α_a α_b g(h + b m_j − a m_i), α = (1, −2, 1), with, per term of
// σ²(τ) = Σ c_p τ^p and u = |h| τ₀:
//   white PM  c₋₂ = 3Q²:        g = Q² at u = 0
//   white FM  c₋₁ = N²:         g = −N² u / 2
//   flicker   c₀ = (0.664B)²:   g = c₀ u² ln u / (4 ln 2)
//   RW FM     c₁ = K²/3:        g = c₁ u³ / 4
// (each gives back its σ²(τ) as E[d²]/(2τ²)). Exact for sampled white PM and
// white FM; for RW FM and flicker the continuous-time form (relative error
// of order (τ₀/τ)²). Rate ramp is deterministic: no covariance.
namespace {
struct PhaseCovariance {
  double q = 0, n = 0, b = 0, k = 0;  // per term, in sample units of lag
  double operator()(double h) const {
    const double a = std::fabs(h);
    double g = -n * a + k * a * a * a;
    if (a > 0) g += b * a * a * std::log(a);
    else g += q;  // exact zero lag only (integer lags)
    return g;
  }
};

template <class G>
double DoubleSecondDifference(const G& g, double h, double mi, double mj) {
  constexpr double alpha[3] = {1, -2, 1};
  double r = 0;
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) r += alpha[a] * alpha[b] * g(h + b * mj - a * mi);
  return r;
}

// The nodes and weights of 4-point Gauss-Legendre on the pieces of [lo, hi]
// between `cuts`, each piece split in `split` parts, in summing order; the
// weight of a node is the one Quadrature multiplies f by.
void QuadratureNodes(std::vector<double> cuts, double lo, double hi, int split, std::vector<double>* weight,
                     std::vector<double>* node) {
  static constexpr double x[4] = {-0.8611363115940526, -0.3399810435848563, 0.3399810435848563, 0.8611363115940526};
  static constexpr double w[4] = {0.3478548451374538, 0.6521451548625461, 0.6521451548625461, 0.3478548451374538};
  cuts.push_back(lo);
  cuts.push_back(hi);
  std::sort(cuts.begin(), cuts.end());
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    const double a = std::max(lo, cuts[c]), b = std::min(hi, cuts[c + 1]);
    if (!(b > a)) continue;
    const double step = (b - a) / split;
    for (int s = 0; s < split; ++s) {
      const double mid = a + (s + 0.5) * step, half = 0.5 * step;
      for (int q = 0; q < 4; ++q) {
        weight->push_back(w[q] * half);
        node->push_back(mid + x[q] * half);
      }
    }
  }
}

// Σ_h N(h) f(h) for a smooth f over [lo, hi] by 4-point Gauss-Legendre on
// the pieces between `cuts`, each piece split in `split` parts.
template <class F>
double Quadrature(std::vector<double> cuts, double lo, double hi, int split, const F& f) {
  std::vector<double> weight, node;
  QuadratureNodes(std::move(cuts), lo, hi, split, &weight, &node);
  double sum = 0;
  for (std::size_t i = 0; i < node.size(); ++i) sum += weight[i] * f(node[i]);
  return sum;
}

// The quadrature of VarianceCovariance's central lags for one geometry (m_i,
// m_j, N, flicker or not): its nodes h, weights, N(h), and ln|x| at the nine
// arguments x = h + b m_j − a m_i of each node. They do not depend on the
// noise coefficients, so the fits of a pooled curve's channels (the same τ
// and N, other coefficients) take the logarithms, most of the time, from here;
// g is then evaluated as PhaseCovariance does, term by term, and the sum is
// the same bits.
struct CentralQuadrature {
  std::size_t m_i = 0, m_j = 0, n_samples = 0;
  bool flicker = false;
  std::vector<double> weight, node, pairs;
  std::vector<double> log_abs;  // 9 per node: [ab * nodes + node], ab = 3a + b
};

std::shared_ptr<const CentralQuadrature> CentralQuadratureOf(std::size_t m_i, std::size_t m_j, std::size_t n_samples,
                                                             bool flicker, double lo, double hi) {
  // Shared by the threads (the channels of FitRestNoise run side by side):
  // up to 96 geometries (about 60 kB each) kept; a pooled curve of 12 τ has 78
  // pairs. A geometry two threads miss at once is built by both, kept once.
  static std::mutex mu;
  static std::vector<std::shared_ptr<const CentralQuadrature>> seen;
  auto same = [&](const CentralQuadrature& q) {
    return q.m_i == m_i && q.m_j == m_j && q.n_samples == n_samples && q.flicker == flicker;
  };
  {
    std::lock_guard<std::mutex> lock(mu);
    for (const auto& q : seen)
      if (same(*q)) return q;
  }
  CentralQuadrature q;
  q.m_i = m_i;
  q.m_j = m_j;
  q.n_samples = n_samples;
  q.flicker = flicker;
  const double mi = static_cast<double>(m_i), mj = static_cast<double>(m_j);
  const double Mi = static_cast<double>(n_samples) + 1 - 2 * mi, Mj = static_cast<double>(n_samples) + 1 - 2 * mj;
  std::vector<double> cuts = {0, Mj - Mi};
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) cuts.push_back(a * mi - b * mj);
  QuadratureNodes(cuts, lo - 0.5, hi + 0.5, 16, &q.weight, &q.node);
  const std::size_t n = q.node.size();
  q.pairs.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double h = q.node[i];
    q.pairs[i] = std::max(0.0, std::min(Mi, Mj - h) - std::max(0.0, -h));
  }
  q.log_abs.resize(9 * n);
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b)
      for (std::size_t i = 0; i < n; ++i) {
        const double x = std::fabs(q.node[i] + b * mj - a * mi);
        q.log_abs[static_cast<std::size_t>(3 * a + b) * n + i] = x > 0 ? std::log(x) : 0.0;
      }
  auto made = std::make_shared<const CentralQuadrature>(std::move(q));
  std::lock_guard<std::mutex> lock(mu);
  for (const auto& k : seen)
    if (same(*k)) return k;
  if (seen.size() >= 96) seen.erase(seen.begin(), seen.begin() + 48);
  seen.push_back(made);
  return made;
}

PhaseCovariance PhaseCovarianceOf(double tau0_s, const std::array<double, 5>& c) {
  auto pos = [](double v) { return std::isfinite(v) && v > 0 ? v : 0.0; };
  PhaseCovariance g;
  g.q = pos(c[0]) / 3;
  g.n = pos(c[1]) * tau0_s / 2;
  g.b = pos(c[2]) * tau0_s * tau0_s / (4 * std::log(2.0));
  g.k = pos(c[3]) * tau0_s * tau0_s * tau0_s / 4;
  return g;
}

// g at the integer lags 0, 1, 2, ... (g is even), computed once and shared by
// every pair of τ of a fit: the direct sum's arguments are integers, so a
// looked-up value is the one g would return, and the sums keep their bits.
class IntegerLagTable {
 public:
  explicit IntegerLagTable(const PhaseCovariance& g) : g_(g) {}
  void Cover(double max_abs_lag) {
    while (static_cast<double>(v_.size()) <= max_abs_lag) v_.push_back(g_(static_cast<double>(v_.size())));
  }
  double operator()(double x) const { return v_[static_cast<std::size_t>(std::fabs(x))]; }

 private:
  PhaseCovariance g_;
  std::vector<double> v_;
};

// AllanVarianceCovariance with g from `table` when given (its PhaseCovariance
// must be PhaseCovarianceOf(tau0_s, c)).
// `direct`: the central quadrature with ln at every node (no cache), the
// reference of the cached path's bits.
double VarianceCovariance(std::size_t m_i, std::size_t m_j, std::size_t n_samples, double tau0_s,
                          const std::array<double, 5>& c, IntegerLagTable* table, bool direct = false) {
  const double mi = static_cast<double>(m_i), mj = static_cast<double>(m_j);
  const double Mi = static_cast<double>(n_samples) + 1 - 2 * mi, Mj = static_cast<double>(n_samples) + 1 - 2 * mj;
  if (!(Mi >= 1 && Mj >= 1) || !(tau0_s > 0) || m_i == 0 || m_j == 0) return kNaN;
  const PhaseCovariance g = PhaseCovarianceOf(tau0_s, c);
  auto pairs = [&](double h) { return std::max(0.0, std::min(Mi, Mj - h) - std::max(0.0, -h)); };
  const double hmin = -(Mi - 1), hmax = Mj - 1, centre = mi - mj;
  // R vanishes outside |h − centre| < m_i + m_j except for flicker, whose
  // tail R ≈ −2 b m_i² m_j² / (h − centre)² (relative error (m/h)²) is summed apart.
  const double width = g.b > 0 ? 40 * (mi + mj) : mi + mj;
  const double lo = std::max(hmin, std::floor(centre - width)), hi = std::min(hmax, std::ceil(centre + width));
  double sum = 0;
  if (hi - lo <= 4096) {
    // The nine arguments h + b m_j − a m_i are integers of magnitude at most
    // max(|lo| + 2m_i, |hi| + 2m_j), shared between lags: g once per argument
    // (IntegerLagTable) instead of nine times per lag.
    IntegerLagTable own(g);
    IntegerLagTable& t = table != nullptr ? *table : own;
    t.Cover(std::max(std::fabs(lo) + 2 * mi, std::fabs(hi) + 2 * mj));
    // g at the arguments lo − 2m_i … hi + 2m_j in order, then R(h) of every lag
    // at once, each built term by term in DoubleSecondDifference's order (the
    // same bits; the loops over lags vectorize).
    const std::size_t count = static_cast<std::size_t>(hi - lo) + 1;
    const double x0 = lo - 2 * mi;
    std::vector<double> gx(count + static_cast<std::size_t>(2 * mi + 2 * mj));
    for (std::size_t i = 0; i < gx.size(); ++i) gx[i] = t(x0 + static_cast<double>(i));
    std::vector<double> r(count, 0.0);
    constexpr double alpha[3] = {1, -2, 1};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        const double w = alpha[a] * alpha[b];
        const double* src = gx.data() + static_cast<std::size_t>(b * mj - a * mi + 2 * mi);
        for (std::size_t i = 0; i < count; ++i) r[i] += w * src[i];
      }
    double h = lo;
    for (std::size_t i = 0; i < count; ++i, h += 1) sum += pairs(h) * r[i] * r[i];
  } else if (direct) {
    std::vector<double> cuts = {0, Mj - Mi};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) cuts.push_back(a * mi - b * mj);
    sum = Quadrature(cuts, lo - 0.5, hi + 0.5, 16, [&](double h) {
      const double r = DoubleSecondDifference(g, h, mi, mj);
      return pairs(h) * r * r;
    });
  } else {
    // Quadrature(cuts, lo − 0.5, hi + 0.5, 16, pairs(h) R(h)²) with R by
    // DoubleSecondDifference, built as in the integer-lag branch: R of every
    // node at once, term by term in the same order (the loops vectorize).
    const std::shared_ptr<const CentralQuadrature> held = CentralQuadratureOf(m_i, m_j, n_samples, g.b > 0, lo, hi);
    const CentralQuadrature& cq = *held;
    const std::size_t count = cq.node.size();
    std::vector<double> r(count, 0.0);
    constexpr double alpha[3] = {1, -2, 1};
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) {
        const double w = alpha[a] * alpha[b], shift_b = b * mj, shift_a = a * mi;
        const double* node = cq.node.data();
        const double* la = cq.log_abs.data() + static_cast<std::size_t>(3 * a + b) * count;
        for (std::size_t i = 0; i < count; ++i) {
          const double x = std::fabs(node[i] + shift_b - shift_a);
          // PhaseCovariance's g, branch free: la is 0 at x = 0, where the
          // flicker part is then 0 and q is added instead; an added 0 changes
          // nothing but the sign of a zero, which R² does not see.
          double gx = -g.n * x + g.k * x * x * x;
          gx += g.b * x * x * la[i];
          gx += x > 0 ? 0.0 : g.q;
          r[i] += w * gx;
        }
      }
    for (std::size_t i = 0; i < count; ++i) sum += cq.weight[i] * (cq.pairs[i] * r[i] * r[i]);
  }
  if (g.b > 0) {
    const double amp = 2 * g.b * mi * mi * mj * mj;
    auto tail = [&](double h) {
      const double x = h - centre, r = amp / (x * x);
      return pairs(h) * r * r;
    };
    // Geometric pieces away from the centre (and the corners of N(h)).
    for (int side : {-1, 1}) {
      const double a = side > 0 ? hi + 0.5 : hmin - 0.5, b = side > 0 ? hmax + 0.5 : lo - 0.5;
      if (!(b > a)) continue;
      std::vector<double> cuts = {0, Mj - Mi};
      const double d_near = side > 0 ? a - centre : centre - b, d_far = side > 0 ? b - centre : centre - a;
      for (double d = d_near * 1.25; d < d_far; d *= 1.25) cuts.push_back(centre + side * d);
      sum += Quadrature(cuts, a, b, 1, tail);
    }
  }
  const double ti = mi * tau0_s, tj = mj * tau0_s;
  return 2 * sum / (4 * ti * ti * tj * tj * Mi * Mj);
}

}  // namespace

double AllanVarianceCovariance(std::size_t m_i, std::size_t m_j, std::size_t n_samples, double tau0_s,
                               const std::array<double, 5>& c) {
  return VarianceCovariance(m_i, m_j, n_samples, tau0_s, c, nullptr);
}

namespace detail {
double AllanVarianceCovarianceDirect(std::size_t m_i, std::size_t m_j, std::size_t n_samples, double tau0_s,
                                     const std::array<double, 5>& c) {
  return VarianceCovariance(m_i, m_j, n_samples, tau0_s, c, nullptr, true);
}
}  // namespace detail

namespace {
// The sample count and the averaging factor of point i of a curve filled by
// Allan() (sample_interval_s and n_clusters set); false otherwise.
bool CurvePoint(const AllanCurve& c, std::size_t i, std::size_t* m, std::size_t* n_samples) {
  if (!(c.sample_interval_s > 0) || c.n_clusters.size() != c.tau_s.size()) return false;
  const double mr = std::round(c.tau_s[i] / c.sample_interval_s);
  if (!(mr >= 1)) return false;
  *m = static_cast<std::size_t>(mr);
  *n_samples = c.n_clusters[i] + 2 * *m - 1;
  return true;
}
}  // namespace

// ---------------------------------------------------------------- term fit
namespace {
// FitAllanTerms; without `with_sd` only the coefficients and values are meant
// (the points taken as independent for the σ, which are then not worth
// reading): the first pass of FitTermsTwice needs no more, and the
// covariance of the points is most of a fit's time.
AllanTerms FitTerms(const AllanCurve& curve, unsigned terms, const std::function<double(double)>& b_shape,
                    bool with_sd) {
  AllanTerms out;
  AllanTerm* term[5] = {&out.quantization, &out.white_noise_density, &out.bias_instability, &out.random_walk,
                        &out.rate_ramp};
  for (int j = 0; j < 5; ++j) term[j]->unit = TermUnit(curve.unit, kPowers[j]);
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < curve.tau_s.size(); ++i)
    if (curve.adev[i] > 0 && std::isfinite(curve.adev[i]) && curve.edf[i] > 0) idx.push_back(i);
  const std::size_t n = idx.size();
  if (n == 0) return out;
  Eigen::VectorXd y(n), edf(n);
  Eigen::MatrixXd f(n, 5);
  for (std::size_t r = 0; r < n; ++r) {
    const std::size_t i = idx[r];
    y[r] = curve.adev[i] * curve.adev[i];
    edf[r] = curve.edf[i];
    for (int j = 0; j < 5; ++j) f(r, j) = std::pow(curve.tau_s[i], kPowers[j]);
    if (b_shape) f(r, 2) = b_shape(curve.tau_s[i]);
  }
  // Weighted non-negative least squares of σ²: var(σ̂²) = 2σ⁴/edf, with σ⁴
  // taken from the model (iteratively reweighted; start from the data).
  Eigen::VectorXd model = y, coef = Eigen::VectorXd::Zero(5), w_fit(n);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(5, 5);
  double chi2 = 0;
  int dof = 0;
  for (int iter = 0; iter < 6; ++iter) {
    Eigen::VectorXd w(n);
    for (std::size_t r = 0; r < n; ++r) w[r] = edf[r] / (2 * std::pow(std::max(model[r], 1e-3 * y[r]), 2));
    double best = std::numeric_limits<double>::infinity();
    Eigen::VectorXd best_coef = Eigen::VectorXd::Zero(5);
    Eigen::MatrixXd best_cov = Eigen::MatrixXd::Zero(5, 5);
    int best_k = 0;
    for (int mask = 1; mask < 32; ++mask) {  // exact NNLS over the 31 subsets
      if (static_cast<unsigned>(mask) & ~terms) continue;
      std::vector<int> cols;
      for (int j = 0; j < 5; ++j)
        if (mask & (1 << j)) cols.push_back(j);
      const int k = static_cast<int>(cols.size());
      if (static_cast<std::size_t>(k) > n) continue;
      Eigen::MatrixXd a(n, k);
      Eigen::VectorXd scale(k);
      for (int c = 0; c < k; ++c) {
        a.col(c) = f.col(cols[c]).cwiseProduct(w.cwiseSqrt());
        scale[c] = a.col(c).norm();
        a.col(c) /= scale[c];
      }
      const Eigen::VectorXd b = y.cwiseProduct(w.cwiseSqrt());
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
      if (qr.rank() < k) continue;
      Eigen::VectorXd x = qr.solve(b);
      if ((x.array() < 0).any()) continue;
      const double sse = (a * x - b).squaredNorm();
      if (sse < best * (1 - 1e-12)) {
        best = sse;
        best_k = k;
        const Eigen::MatrixXd ata_inv = (a.transpose() * a).inverse();
        best_coef.setZero();
        best_cov.setZero();
        for (int c = 0; c < k; ++c) {
          best_coef[cols[c]] = x[c] / scale[c];
          for (int d = 0; d < k; ++d) best_cov(cols[c], cols[d]) = ata_inv(c, d) / (scale[c] * scale[d]);
        }
      }
    }
    if (!std::isfinite(best)) return out;
    w_fit = w;
    coef = best_coef;
    cov = best_cov;
    chi2 = best;
    dof = static_cast<int>(n) - best_k;
    model = f * coef;
  }
  const double chi2_red = dof > 0 ? chi2 / dof : kNaN;
  out.chi2_per_dof = chi2_red;
  for (int j = 0; j < 5; ++j) out.coefficients[j] = coef[j];
  const double inflate = std::isfinite(chi2_red) ? std::max(1.0, chi2_red) : 1.0;
  // Dominance: the term with the largest share of the fitted σ² at each τ.
  std::vector<int> dom(n, -1);
  for (std::size_t r = 0; r < n; ++r) {
    double big = 0;
    for (int j = 0; j < 5; ++j)
      if (coef[j] * f(r, j) > big) { big = coef[j] * f(r, j); dom[r] = j; }
  }
  Eigen::VectorXd w(n);
  for (std::size_t r = 0; r < n; ++r) w[r] = edf[r] / (2 * model[r] * model[r]);
  // The covariance of the fitted points under the fitted model (docs/allan.md,
  // "Term uncertainty"), computed as needed; without τ₀ (a curve not made by
  // Allan()) the points are taken as independent, as before.
  std::array<double, 5> model_coef;
  for (int j = 0; j < 5; ++j) model_coef[j] = coef[j];
  std::vector<std::size_t> pm(n), pn(n);
  bool correlated = with_sd;
  for (std::size_t r = 0; r < n && correlated; ++r) correlated = CurvePoint(curve, idx[r], &pm[r], &pn[r]);
  Eigen::MatrixXd point_cov = Eigen::MatrixXd::Constant(n, n, kNaN);
  IntegerLagTable lag_table(PhaseCovarianceOf(curve.sample_interval_s, model_coef));
  auto pcov = [&](std::size_t r, std::size_t s) {
    if (std::isnan(point_cov(r, s)))
      point_cov(r, s) = point_cov(s, r) =
          VarianceCovariance(pm[r], pm[s], pn[r], curve.sample_interval_s, model_coef, &lag_table);
    return point_cov(r, s);
  };
  // Cov(Σ_r x_r y_r, Σ_r z_r y_r) (sandwich); var(Σ_r a_r y_r) is linear_cov(a, a).
  auto linear_cov = [&](const Eigen::VectorXd& x, const Eigen::VectorXd& z) {
    double v = 0;
    for (std::size_t r = 0; r < n; ++r)
      if (x[r] != 0)
        for (std::size_t s = 0; s < n; ++s)
          if (z[s] != 0) v += x[r] * z[s] * pcov(r, s);
    return v;
  };
  auto linear_var = [&](const Eigen::VectorXd& a) { return linear_cov(a, a); };
  for (int j = 0; j < 5; ++j)
    if (coef[j] > 0)
      out.coefficient_sd[j] =
          std::sqrt(correlated ? linear_var(w_fit.cwiseProduct(f * cov.col(j))) : cov(j, j) * inflate);
  for (int j = 0; j < 5; ++j) {
    AllanTerm& t = *term[j];
    double c = coef[j], var_c = cov(j, j) * inflate;
    bool one_parameter = false;
    std::vector<std::size_t> rows;
    for (std::size_t r = 0; r < n; ++r)
      if (dom[r] == j) rows.push_back(r);
    if (!rows.empty()) {
      t.tau_min_s = curve.tau_s[idx[rows.front()]];
      t.tau_max_s = curve.tau_s[idx[rows.back()]];
      // One-parameter weighted fit over the dominance range, the other terms
      // of the joint fit subtracted.
      double num = 0, den = 0;
      for (std::size_t r : rows) {
        const double resid = y[r] - (model[r] - coef[j] * f(r, j));
        num += w[r] * resid * f(r, j);
        den += w[r] * f(r, j) * f(r, j);
      }
      if (den > 0 && num > 0) {
        one_parameter = true;
        c = num / den;
        double chi = 0;
        for (std::size_t r : rows) {
          const double e = y[r] - (model[r] - coef[j] * f(r, j)) - c * f(r, j);
          chi += w[r] * e * e;
        }
        const double red = rows.size() > 1 ? chi / (rows.size() - 1) : 1.0;
        var_c = std::max(1.0, red) / den;
        if (correlated) {
          // c = Σ_range a_r (y_r − Σ_{l≠j} c_l f_rl), a_r = w_r f_rj / den, and each
          // joint c_l = b_l · y: c = a·y − Σ_l α_l c_l, α_l = Σ_r a_r f_rl. The c_l
          // are non-negative: a term kept near zero (a Q or B the noise may not
          // have) scatters as max(0, X_l), X_l Gaussian with its mean at c_l, not as
          // X_l. Its variance v_l and, by Stein's lemma, Cov(a·y, max(0, X_l)) =
          // P(X_l > 0) Cov(a·y, X_l) replace the linear ones (docs/allan.md, "Term
          // uncertainty"); a term far from zero (P = 1) is plain propagation.
          Eigen::VectorXd a = Eigen::VectorXd::Zero(n);
          for (std::size_t r : rows) a[r] = w[r] * f(r, j) / den;
          std::vector<Eigen::VectorXd> b;
          std::vector<double> alpha, p, v;
          for (int l = 0; l < 5; ++l) {
            if (l == j || !(coef[l] > 0)) continue;
            b.push_back(w_fit.cwiseProduct(f * cov.col(l)));
            const double sd = std::sqrt(std::max(linear_var(b.back()), 0.0));
            const double z = sd > 0 ? coef[l] / sd : INFINITY;
            const double cdf = 0.5 * std::erfc(-z / std::sqrt(2.0));
            const double pdf = std::isfinite(z) ? std::exp(-0.5 * z * z) / std::sqrt(2 * M_PI) : 0.0;
            const double m1 = coef[l] * cdf + sd * pdf, m2 = (coef[l] * coef[l] + sd * sd) * cdf + coef[l] * sd * pdf;
            alpha.push_back(a.dot(f.col(l)));
            p.push_back(cdf);
            v.push_back(std::max(m2 - m1 * m1, 0.0));
          }
          var_c = linear_var(a);
          for (std::size_t q = 0; q < b.size(); ++q) {
            var_c += alpha[q] * alpha[q] * v[q] - 2 * alpha[q] * p[q] * linear_cov(a, b[q]);
            for (std::size_t u = 0; u < b.size(); ++u)
              if (u != q) var_c += alpha[q] * alpha[u] * p[q] * p[u] * linear_cov(b[q], b[u]);
          }
          var_c = std::max(var_c, 0.0);
        }
      }
    }
    if (correlated && !one_parameter && c > 0) {
      // Joint weighted LS c = e_jᵀ P Fᵀ W y, P = (Fᵀ W F)⁻¹ (zero outside the chosen terms).
      const Eigen::VectorXd a = w_fit.cwiseProduct(f * cov.col(j));
      var_c = linear_var(a);
    }
    if (c <= 0) {
      t.value = 0;
      continue;
    }
    t.value = std::sqrt(c / kScale[j]);
    t.sd = std::sqrt(var_c) / (2 * std::sqrt(c * kScale[j]));
    if (j == 2 && !rows.empty()) {  // IEEE 952: B = σ_min / 0.664 over the flat range
      std::size_t best = rows.front();
      for (std::size_t r : rows)
        if (y[r] < y[best]) best = r;
      const double s = std::sqrt(y[best]);
      t.value = s / kFlickerFloor;
      t.sd = s / std::sqrt(2 * edf[best]) / kFlickerFloor;
    }
  }
  return out;
}
}  // namespace

AllanTerms FitAllanTerms(const AllanCurve& curve, unsigned terms, const std::function<double(double)>& b_shape) {
  return FitTerms(curve, terms, b_shape, true);
}

namespace {
// The terms of a curve whose confidence `fill` sets from its noise_alpha; then
// a second pass with the noise type at each τ from the slope of the fitted model.
// The first pass's coefficients only choose the noise types: its σ are not
// computed unless it is the only pass.
void FitTermsTwice(AllanCurve& cv, const std::function<void(AllanCurve&)>& fill) {
  cv.terms = FitTerms(cv, 31, {}, false);
  bool any = false;
  for (std::size_t i = 0; i < cv.tau_s.size(); ++i) {
    double num = 0, den = 0;
    for (int j = 0; j < 5; ++j) {
      const double part = cv.terms.coefficients[j] * std::pow(cv.tau_s[i], kPowers[j]);
      if (!(part > 0)) continue;
      num += 0.5 * kPowers[j] * part;
      den += part;
    }
    if (den > 0) {
      cv.noise_alpha[i] = AlphaFromSlope(num / den);
      any = true;
    }
  }
  if (any) fill(cv);
  cv.terms = FitAllanTerms(cv);
}

// Confidence of a pooled curve: at point i the EDF is the sum over the records
// of lengths[i] (samples) that hold it.
void FillPooledConfidence(AllanCurve& c, const std::vector<std::vector<std::size_t>>& lengths, double confidence) {
  FillIntervals(c, confidence, [&](std::size_t i) {
    const std::size_t m = static_cast<std::size_t>(std::llround(c.tau_s[i] / c.sample_interval_s));
    double edf = 0;
    for (std::size_t len : lengths[i]) edf += AllanEdf(len + 1, m, c.noise_alpha[i]);
    return edf;
  });
}
}  // namespace

// ---------------------------------------------------------------- main entry
namespace {
// σ(τ) of every channel (tau_s, adev, n_clusters, sample_interval_s), without
// confidence intervals or terms.
AllanResult AllanDeviations(std::vector<AllanInput>& channels, const AllanOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw Error(e);
  if (channels.empty()) throw Error("no channels to analyse");
  const std::size_t n = channels[0].samples.size();
  for (const auto& c : channels)
    if (c.samples.size() != n)
      throw Error(fmt::format("channels {} and {} differ in length: {} and {} samples", channels[0].name, c.name, n,
                              c.samples.size()));
  const std::vector<std::size_t> ms = AllanAveragingFactors(n, o);
  const double tau0 = 1.0 / o.sample_rate_hz;
  const std::size_t nc = channels.size(), nt = ms.size();

  // Progress in units of samples touched.
  const double total = static_cast<double>(n) * nc * (1 + nt);
  std::atomic<std::size_t> done{0};
  std::mutex progress_mu;
  auto report = [&](std::size_t work) {
    const std::size_t d = done.fetch_add(work) + work;
    if (o.progress) {
      std::lock_guard<std::mutex> lock(progress_mu);
      o.progress(std::min(1.0, d / total));
    }
  };

  PrefixSums(channels, n, o.num_threads, report);

  AllanResult res;
  res.sample_rate_hz = o.sample_rate_hz;
  res.samples = n;
  res.channels.resize(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    AllanCurve& cv = res.channels[c];
    cv.name = channels[c].name;
    cv.unit = channels[c].unit;
    cv.tau_s.resize(nt);
    cv.adev.resize(nt);
    cv.n_clusters.resize(nt);
    cv.sample_interval_s = tau0;
  }
  // Sweeps of up to kSweepTaus τ; in each, (channel, tile) jobs write block sums
  // that are then added in block order (see TileSums).
  std::vector<double> sums;
  for (std::size_t first = 0; first < nt; first += kSweepTaus) {
    const std::size_t taus = std::min(kSweepTaus, nt - first);
    const std::size_t* m = ms.data() + first;
    const std::size_t blocks = (n - 2 * m[0] + kSumBlock - 1) / kSumBlock;  // of the smallest m
    const std::size_t tiles = (blocks + kTileBlocks - 1) / kTileBlocks;
    sums.assign(nc * taus * blocks, 0.0);
    ParallelFor(nc * tiles, ThreadCount(o.num_threads, nc * tiles), [&](std::size_t job) {
      const std::size_t c = job / tiles, b0 = job % tiles * kTileBlocks;
      const std::size_t b1 = std::min(blocks, b0 + kTileBlocks);
      RunTile({channels[c].samples.data(), n, m, taus, b0, b1, sums.data() + c * taus * blocks, blocks});
      std::size_t terms = 0;
      for (std::size_t i = 0; i < taus; ++i)
        terms += std::min(n - 2 * m[i], b1 * kSumBlock) - std::min(n - 2 * m[i], b0 * kSumBlock);
      report(terms);
    });
    for (std::size_t c = 0; c < nc; ++c)
      for (std::size_t i = 0; i < taus; ++i) {
        const double* p = channels[c].samples.data();
        const double d0 = p[2 * m[i] - 1] - 2.0 * p[m[i] - 1];  // k = 0 (θ_0 = 0)
        long double s = static_cast<long double>(d0) * d0;
        const double* block = sums.data() + (c * taus + i) * blocks;
        for (std::size_t b = 0, nb = (n - 2 * m[i] + kSumBlock - 1) / kSumBlock; b < nb; ++b) s += block[b];
        const std::size_t terms = n + 1 - 2 * m[i];
        AllanCurve& cv = res.channels[c];
        cv.tau_s[first + i] = m[i] * tau0;
        cv.adev[first + i] = static_cast<double>(std::sqrt(s / (2.0L * m[i] * m[i] * terms)));
        cv.n_clusters[first + i] = terms;
      }
  }
  return res;
}
}  // namespace

AllanResult Allan(std::vector<AllanInput> channels, const AllanOptions& o) {
  AllanResult res = AllanDeviations(channels, o);
  const std::size_t n = res.samples;
  for (AllanCurve& cv : res.channels) {
    cv.noise_alpha = AlphaFromCurve(cv);
    FillConfidence(cv, n, o.confidence);
    if (o.fit_terms) FitTermsTwice(cv, [&](AllanCurve& c) { FillConfidence(c, n, o.confidence); });
  }
  return res;
}

AllanCurve Allan(std::span<const double> samples, const AllanOptions& options, const std::string& name,
                 const std::string& unit) {
  std::vector<AllanInput> in(1);
  in[0].name = name;
  in[0].unit = unit;
  in[0].samples.assign(samples.begin(), samples.end());
  return std::move(Allan(std::move(in), options).channels[0]);
}

// ---------------------------------------------------------------- sampling
SamplingCheck CheckUniformSampling(std::span<const double> t, double tolerance) {
  if (t.size() < 2) throw Error(fmt::format("record too short: {} timestamps; need at least 2", t.size()));
  double min_dt = std::numeric_limits<double>::infinity(), max_dt = -min_dt;
  for (std::size_t i = 1; i < t.size(); ++i) {
    const double dt = t[i] - t[i - 1];
    if (!(dt > 0))
      throw Error(fmt::format("timestamps are not increasing at sample {}: t = {} s after {} s", i, Num(t[i]),
                              Num(t[i - 1])));
    min_dt = std::min(min_dt, dt);
    max_dt = std::max(max_dt, dt);
  }
  SamplingCheck s;
  s.interval_s = (t.back() - t.front()) / static_cast<double>(t.size() - 1);
  s.sample_rate_hz = 1.0 / s.interval_s;
  s.jitter_s = std::max(max_dt - s.interval_s, s.interval_s - min_dt);
  if (s.jitter_s > tolerance * s.interval_s)
    throw Error(fmt::format(
        "timestamps are not uniform: mean interval {} s, jitter {} s ({:.3g} % of the interval) exceeds the "
        "tolerance of {:.3g} %; resample the record first",
        Num(s.interval_s), Num(s.jitter_s), 100 * s.jitter_s / s.interval_s, 100 * tolerance));
  return s;
}

std::vector<double> ResampleUniform(std::span<const double> t, std::span<const double> y, double rate) {
  if (t.size() != y.size() || t.size() < 2) throw Error("ResampleUniform: need at least 2 samples with timestamps");
  if (!(rate > 0)) throw Error(fmt::format("invalid option: sample_rate_hz = {} (Hz); expected > 0", Num(rate)));
  const std::size_t count = static_cast<std::size_t>(std::floor((t.back() - t.front()) * rate + 1e-9)) + 1;
  std::vector<double> out(count);
  std::size_t j = 0;
  for (std::size_t k = 0; k < count; ++k) {
    const double tk = t.front() + k / rate;
    while (j + 2 < t.size() && t[j + 1] < tk) ++j;
    const double u = (tk - t[j]) / (t[j + 1] - t[j]);
    out[k] = y[j] + std::clamp(u, 0.0, 1.0) * (y[j + 1] - y[j]);
  }
  return out;
}

bool AllanTermEngineering(const std::string& u, const std::string& term, double v, double* ev, std::string* eu) {
  using namespace units;
  if (u == "rad/s") {
    if (term == "white_noise_density") { *ev = v / kDegPerSqrtHour; *eu = "deg/sqrt(h)"; return true; }
    if (term == "bias_instability") { *ev = v / kDegPerHour; *eu = "deg/h"; return true; }
    if (term == "random_walk") { *ev = v / (kDegPerHour / 60.0); *eu = "deg/h/sqrt(h)"; return true; }
  } else if (u == "m/s^2") {
    if (term == "white_noise_density") { *ev = v / kMicroG; *eu = "ug/sqrt(Hz)"; return true; }
    if (term == "bias_instability") { *ev = v / kMicroG; *eu = "ug"; return true; }
    if (term == "random_walk") { *ev = v / kMicroG * 60.0; *eu = "ug/sqrt(h)"; return true; }
  }
  return false;
}

AllanCurve PooledAllan(const std::vector<std::span<const double>>& records, const AllanOptions& o,
                       const std::string& name, const std::string& unit) {
  if (const std::string e = o.Validate(); !e.empty()) throw Error(e);
  std::size_t longest = 0;
  for (const auto& r : records) longest = std::max(longest, r.size());
  if (longest < 3)
    throw Error(fmt::format("{}: no record of at least 3 samples among {} to pool an Allan deviation from", name,
                            records.size()));
  const double tau0 = 1.0 / o.sample_rate_hz;
  const std::vector<std::size_t> ms = AllanAveragingFactors(longest, o);
  std::vector<long double> sum(ms.size(), 0.0L);
  std::vector<std::size_t> clusters(ms.size(), 0);
  std::vector<std::vector<std::size_t>> lengths(ms.size());
  AllanOptions each = o;
  each.fit_terms = false;
  each.progress = {};
  each.taus = TauSelection::kList;
  each.tau_max_s = std::numeric_limits<double>::infinity();
  for (const auto& r : records) {
    if (r.size() < 3) continue;
    each.tau_list_s.clear();
    for (std::size_t m : ms)
      if (m <= (r.size() - 1) / 2) each.tau_list_s.push_back(m * tau0);
    if (each.tau_list_s.empty()) continue;
    // Only σ(τ) of each record is pooled: no intervals or terms of its own.
    std::vector<AllanInput> in(1);
    in[0].name = name;
    in[0].unit = unit;
    in[0].samples.assign(r.begin(), r.end());
    const AllanCurve c = std::move(AllanDeviations(in, each).channels[0]);
    for (std::size_t i = 0, k = 0; i < c.tau_s.size(); ++i) {
      const auto m = static_cast<std::size_t>(std::llround(c.tau_s[i] / tau0));
      while (ms[k] != m) ++k;
      sum[k] += static_cast<long double>(c.n_clusters[i]) * c.adev[i] * c.adev[i];
      clusters[k] += c.n_clusters[i];
      lengths[k].push_back(r.size());
    }
  }
  AllanCurve out;
  out.name = name;
  out.unit = unit;
  out.sample_interval_s = tau0;
  std::vector<std::vector<std::size_t>> kept;
  for (std::size_t k = 0; k < ms.size(); ++k) {
    if (clusters[k] == 0) continue;
    out.tau_s.push_back(ms[k] * tau0);
    out.adev.push_back(static_cast<double>(std::sqrt(sum[k] / clusters[k])));
    out.n_clusters.push_back(clusters[k]);
    kept.push_back(lengths[k]);
  }
  out.noise_alpha = AlphaFromCurve(out);
  FillPooledConfidence(out, kept, o.confidence);
  if (o.fit_terms) FitTermsTwice(out, [&](AllanCurve& c) { FillPooledConfidence(c, kept, o.confidence); });
  return out;
}

}  // namespace strapcal
