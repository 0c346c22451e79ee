#pragma once
// Private helper of the enum ToString/Parse pairs: the list of words for
// messages, and the parse that names them when a word is unknown.
#include <fmt/format.h>

#include <string>

#include "strapcal/error.hpp"

namespace strapcal::enum_words {

/// "a, b or c" (or "a, b, c" with `last` = ", ") of ToString over `all`.
template <typename E, std::size_t N>
std::string List(const E (&all)[N], const char* last = " or ") {
  std::string s;
  for (std::size_t i = 0; i < N; ++i) s += fmt::format("{}{}", i == 0 ? "" : i + 1 == N ? last : ", ", ToString(all[i]));
  return s;
}

/// The value whose ToString is `s`; else UsageError `unknown WHAT "s"; expected a, b or c`
/// (`one_of`: "expected one of a, b, c").
template <typename E, std::size_t N>
E Parse(const std::string& s, const E (&all)[N], const char* what, bool one_of = false) {
  for (E e : all)
    if (s == ToString(e)) return e;
  throw UsageError(fmt::format("unknown {} \"{}\"; expected {}{}", what, s, one_of ? "one of " : "",
                               List(all, one_of ? ", " : " or ")));
}

}  // namespace strapcal::enum_words
