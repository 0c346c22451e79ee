#pragma once
/// @file printable.hpp
/// Echoing input in messages safely.
#include <string>
#include <string_view>

namespace strapcal {

/// `s` as it may be echoed in a message: at most `max` bytes, bytes outside
/// printable ASCII written as \xNN (binary input must not reach the terminal raw).
inline std::string Printable(std::string_view s, std::size_t max = 40) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  for (std::size_t i = 0; i < s.size() && i < max; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f && c != '\\') {
      out.push_back(static_cast<char>(c));
    } else {
      out += "\\x";
      out.push_back(kHex[c >> 4]);
      out.push_back(kHex[c & 15]);
    }
  }
  if (s.size() > max) out += "...";
  return out;
}

}  // namespace strapcal
