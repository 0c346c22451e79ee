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

/// A whole message as the CLI prints it: control bytes (but the line breaks)
/// written as \xNN, each line cut at `max_line` bytes and the message at
/// `max_lines` lines, so that no input reaches the terminal raw or by megabytes.
inline std::string ForTerminal(std::string_view s, std::size_t max_line = 1000, std::size_t max_lines = 10) {
  static const char* kHex = "0123456789abcdef";
  std::string out;
  std::size_t col = 0, lines = 1;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c == '\n') {
      if (i + 1 == s.size()) break;
      if (++lines > max_lines) {
        out += "\n...";
        break;
      }
      out.push_back('\n');
      col = 0;
      continue;
    }
    if (col >= max_line) {
      if (col == max_line) out += "...";
      ++col;
      continue;
    }
    if (c < 0x20 || c == 0x7f) {
      out += "\\x";
      out.push_back(kHex[c >> 4]);
      out.push_back(kHex[c & 15]);
      col += 4;
    } else {
      out.push_back(static_cast<char>(c));
      ++col;
    }
  }
  return out;
}

}  // namespace strapcal
