#include "strapcal/fixed_text.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <fmt/format.h>
#include <limits>
#include <random>
#include <string>

namespace {

std::string Fixed(double v, int decimals) {
  char buf[400];
  return std::string(buf, strapcal::AppendFixed(buf, v, decimals));
}

std::string Integer(long long v) {
  char buf[strapcal::kMaxFixedTextChars];
  return std::string(buf, strapcal::AppendInteger(buf, v));
}

// Counts the values where AppendFixed differs from fmt, reporting the first few.
struct Compare {
  long checked = 0, differ = 0;
  void operator()(double v, int d) {
    ++checked;
    const std::string got = Fixed(v, d), want = fmt::format("{:.{}f}", v, d);
    if (got != want && ++differ <= 5) ADD_FAILURE() << fmt::format("{:.17g} at {} decimals: {} not {}", v, d, got, want);
  }
};

}  // namespace

TEST(FixedText, WritesIntegersAsFmtDoes) {
  std::mt19937_64 g(1);
  for (long long v : {0LL, 1LL, -1LL, 9LL, 10LL, 99LL, 100LL, -100LL, 12345LL, std::numeric_limits<long long>::max(),
                      std::numeric_limits<long long>::min()})
    EXPECT_EQ(Integer(v), fmt::format("{}", v));
  for (int i = 0; i < 200000; ++i) {
    const long long v = static_cast<long long>(g()) >> (g() % 64);
    ASSERT_EQ(Integer(v), fmt::format("{}", v));
  }
}

TEST(FixedText, WritesFixedPointAsFmtDoesOnSampleTimesTiesAndRandomDoubles) {
  Compare cmp;
  std::mt19937_64 g(2);
  for (int d = 0; d <= 9; ++d) {
    // Sample times of common rates; k/128 and k/1024 give exact ties at 6 decimals.
    for (long k = 0; k < 8000; ++k)
      for (double dt : {0.005, 0.01, 0.001, 1.0 / 128, 1.0 / 1024, 1.0 / 400, 1e-7}) cmp(k * dt, d), cmp(-k * dt, d);
    for (int i = 0; i < 10000; ++i) {
      std::uint64_t bits = g();
      double v;
      std::memcpy(&v, &bits, sizeof v);
      cmp(v, d);  // any double, inf and nan included
      const double w = std::ldexp(static_cast<double>(g() >> 11), static_cast<int>(g() % 130) - 118);
      cmp(w, d), cmp(-w, d);
    }
    for (double v : {0.0, -0.0, 0.5, 1.5, 2.5, -0.5, 9.5, 99.5, 0.05, 0.15, 0.25, 0.125, 0.375, 1e-300, 5e-324,
                     -5e-324, 1.7e308, 9.2e18, 9.3e18, 1.8e19, 4.5e15, 9.007199254740993e15,
                     std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN()})
      cmp(v, d);
  }
  EXPECT_EQ(cmp.differ, 0) << "of " << cmp.checked;
  EXPECT_GT(cmp.checked, 1'000'000);
}
