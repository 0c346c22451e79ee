// libFuzzer target: a batch manifest (ManifestFromJsonText, behind LoadManifest
// and `strapcal batch`). What it accepts must be runnable: every unit has a
// serial and an input or a simulation, and its options are valid.
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/batch.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::Manifest m = strapcal::ManifestFromJsonText(text, "fuzz/manifest.json", "/nonexistent-base");
    for (const auto& u : m.units) {
      if (u.serial.empty() || (u.input.empty() && !u.simulate)) std::abort();
      if (!u.options.Validate().empty()) std::abort();
    }
  });
}
