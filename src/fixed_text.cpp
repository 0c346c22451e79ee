// Integer and fixed-point text; see include/strapcal/fixed_text.hpp.
#include "strapcal/fixed_text.hpp"

#include <cstring>
#include <fmt/format.h>

namespace strapcal {
namespace {

constexpr std::uint64_t kPow10[] = {1, 10, 100, 1000, 10000, 100000, 1000000, 10000000, 100000000, 1000000000};

// "00" … "99": two digits per division.
constexpr char kPairs[] =
    "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
    "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
    "8081828384858687888990919293949596979899";

int DigitCount(std::uint64_t v) {
  int n = 1;
  for (std::uint64_t limit = 10; n < 20 && v >= limit; limit *= 10) ++n;
  return n;
}

// Writes the digits from the end backwards, two at a time.
char* AppendUnsigned(char* out, std::uint64_t v) {
  char* p = out + DigitCount(v);
  char* const end = p;
  while (v >= 100) {
    const unsigned r = static_cast<unsigned>(v % 100);
    v /= 100;
    p -= 2;
    p[0] = kPairs[2 * r];
    p[1] = kPairs[2 * r + 1];
  }
  if (v >= 10) {
    p[-2] = kPairs[2 * v];
    p[-1] = kPairs[2 * v + 1];
  } else {
    p[-1] = static_cast<char>('0' + v);
  }
  return end;
}

}  // namespace

char* AppendInteger(char* out, long long v) {
  if (v < 0) {
    *out++ = '-';
    return AppendUnsigned(out, 0ull - static_cast<std::uint64_t>(v));
  }
  return AppendUnsigned(out, static_cast<std::uint64_t>(v));
}

char* AppendFixed(char* out, double v, int decimals) {
  __extension__ typedef unsigned __int128 U128;
  std::uint64_t bits;
  std::memcpy(&bits, &v, sizeof bits);
  const int biased = static_cast<int>(bits >> 52 & 0x7ff);
  // |v| = mant · 2^e with mant < 2^53.
  std::uint64_t mant = bits & ((std::uint64_t{1} << 52) - 1);
  const int e = biased == 0 ? -1074 : biased - 1075;
  if (biased != 0) mant |= std::uint64_t{1} << 52;
  if (biased == 0x7ff || e > 10 || decimals < 0 || decimals > 9)  // inf, nan, |v| ≥ 2^63: rare
    return fmt::format_to(out, "{:.{}f}", v, decimals);
  // n = |v| · 10^decimals rounded half to even, exactly (below 2^94).
  U128 n;
  if (e >= 0) {
    n = (static_cast<U128>(mant) << e) * kPow10[decimals];
  } else if (e <= -100) {
    n = 0;  // |v| < 2^-47: rounds to zero at 9 decimals
  } else {
    const U128 x = static_cast<U128>(mant) * kPow10[decimals];
    const int s = -e;
    n = x >> s;
    const U128 rem = x - (n << s), half = static_cast<U128>(1) << (s - 1);
    if (rem > half || (rem == half && (n & 1))) ++n;
  }
  if (bits >> 63) *out++ = '-';  // fmt keeps the sign of a value that rounds to zero
  const std::uint64_t scale = kPow10[decimals];
  std::uint64_t whole, frac;
  if ((n >> 64) == 0) {
    const std::uint64_t n64 = static_cast<std::uint64_t>(n);
    whole = n64 / scale;
    frac = n64 % scale;
  } else {
    whole = static_cast<std::uint64_t>(n / scale);
    frac = static_cast<std::uint64_t>(n % scale);
  }
  out = AppendUnsigned(out, whole);
  if (decimals > 0) {
    *out++ = '.';
    for (int i = decimals - 1; i >= 0; --i) {
      out[i] = static_cast<char>('0' + frac % 10);
      frac /= 10;
    }
    out += decimals;
  }
  return out;
}

}  // namespace strapcal
