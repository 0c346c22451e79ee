#pragma once
/// @file rng.hpp
/// strapcal's own seeded random numbers: xoshiro256** seeded by splitmix64,
/// and Marsaglia's polar method for Gaussians. std:: distributions differ
/// between standard libraries; these give the same stream on any machine.
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>

namespace strapcal {

class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    for (auto& s : s_) s = SplitMix(seed);
  }
  /// Next 64 random bits.
  std::uint64_t NextU64() {
    const std::uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }
  /// Uniform in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }
  /// Standard normal N(0, 1).
  double Gaussian() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u, v, s;
    do {
      u = 2.0 * Uniform() - 1.0;
      v = 2.0 * Uniform() - 1.0;
      s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    const double m = std::sqrt(-2.0 * std::log(s) / s);
    spare_ = v * m;
    has_spare_ = true;
    return u * m;
  }
  /// Fills out[0 … n−1] with the values of n calls of Gaussian(), faster: the
  /// candidate pairs are drawn first (a rejection costs no branch), then the
  /// logarithms and square roots are taken in loops of their own.
  void Gaussians(double* out, std::size_t n) {
    std::size_t i = 0;
    if (n > 0 && has_spare_) {
      out[i++] = spare_;
      has_spare_ = false;
    }
    constexpr std::size_t kPairs = 64;
    double u[kPairs], v[kPairs], s[kPairs];
    while (i < n) {
      const std::size_t want = std::min(kPairs, (n - i + 1) / 2);
      std::size_t got = 0;
      while (got < want) {
        const double a = 2.0 * Uniform() - 1.0, b = 2.0 * Uniform() - 1.0, q = a * a + b * b;
        u[got] = a, v[got] = b, s[got] = q;
        got += (q < 1.0) & (q != 0.0);  // kept: the next candidate goes to the next slot
      }
      for (std::size_t j = 0; j < got; ++j) s[j] = std::sqrt(-2.0 * std::log(s[j]) / s[j]);
      for (std::size_t j = 0; j < got; ++j) {
        out[i++] = u[j] * s[j];
        if (i < n) {
          out[i++] = v[j] * s[j];
        } else {
          spare_ = v[j] * s[j];
          has_spare_ = true;
        }
      }
    }
  }
  /// An independent stream for sub-task `k` (e.g. one per channel).
  Rng Split(std::uint64_t k) { return Rng(NextU64() ^ (0x9E3779B97F4A7C15ULL * (k + 1))); }

 private:
  static std::uint64_t Rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  static std::uint64_t SplitMix(std::uint64_t& x) {
    std::uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  std::uint64_t s_[4];
  double spare_ = 0;
  bool has_spare_ = false;
};

}  // namespace strapcal
