// libFuzzer target: session.json (SessionFromJsonText, behind LoadSession), and
// its windows resolved against a recording (ResolveWindows, WindowTimes), as
// `calibrate --session` uses them.
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const strapcal::Recording rec = [] {
    strapcal::Recording r;
    for (int i = 0; i < 1000; ++i) {
      r.t.push_back(0.01 * i);
      r.gyro.emplace_back(0, 0, 0);
      r.accel.emplace_back(0, 0, 0);
    }
    return r;
  }();
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    strapcal::Session s = strapcal::SessionFromJsonText(text, "fuzz/session.json");
    if (s.sample_rate_hz < 0) std::abort();
    for (const auto& p : s.positions)
      if (!p.start_sample && !(p.end_s > p.start_s)) std::abort();
    for (const auto& r : s.rotations)
      if (r.rate_radps == 0 && !r.angle_rad) std::abort();
    strapcal::ResolveWindows(&s, rec);
    for (const auto& p : s.positions)
      if (!(p.end_s > p.start_s)) std::abort();
  });
}
