#pragma once
// Shared body of strapcal's libFuzzer targets: a reader may reject any input
// with strapcal::Error (that is its contract); any other exception, a crash,
// a leak or undefined behaviour is a finding. See docs/reliability.md.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "strapcal/error.hpp"

namespace strapcal::fuzz {

/// Runs `f`, which may throw strapcal::Error with a message and nothing else.
template <typename F>
int Guard(F&& f) {
  try {
    f();
  } catch (const strapcal::Error& e) {
    // Expected: bad input is refused with a message. It must say something.
    if (e.what()[0] == '\0') {
      std::fprintf(stderr, "strapcal::Error with an empty message\n");
      std::abort();
    }
  } catch (const std::exception& e) {
    // Anything else would reach the CLI as "internal error" (exit 3).
    std::fprintf(stderr, "unexpected exception (not strapcal::Error): %s\n", e.what());
    std::abort();
  }
  return 0;
}

/// Guard() around `parse` of the input as text.
template <typename F>
int Run(const std::uint8_t* data, std::size_t size, F&& parse) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  return Guard([&] { parse(text); });
}

}  // namespace strapcal::fuzz
