// libFuzzer target: session.json (SessionFromJsonText, behind LoadSession).
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::Session s = strapcal::SessionFromJsonText(text, "fuzz/session.json");
    if (!(s.sample_rate_hz > 0)) std::abort();
    for (const auto& p : s.positions)
      if (!(p.end_s > p.start_s)) std::abort();
  });
}
