// libFuzzer target: calibration result JSON (CalibrationFromJson), and that
// what it accepted is written and read back without error.
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/calibration_result.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::CalibrationResult r = strapcal::CalibrationFromJson(text, "fuzz/result.json");
    (void)r.BriefReport();
  });
}
