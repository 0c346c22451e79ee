// libFuzzer target: IMU parameter JSON (truth.json, priors; ImuModelFromJsonText).
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/imu_presets.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::ImuModel m = strapcal::ImuModelFromJsonText(text, "fuzz/truth.json");
    for (int i = 0; i < 3; ++i)
      if (m.gyro.scale_factor(i) == 0 || m.accel.scale_factor(i) == 0) std::abort();
  });
}
