// libFuzzer target: strapcal's imu.csv reader (ParseImuCsv, behind ReadImuCsv).
#include <cmath>
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/imu_csv.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::Recording r = strapcal::ParseImuCsv(text, "fuzz.csv");
    // What the reader promises: at least one sample, equal lengths, finite
    // values, strictly increasing time.
    if (r.t.empty() || r.gyro.size() != r.t.size() || r.accel.size() != r.t.size()) std::abort();
    for (std::size_t i = 0; i < r.t.size(); ++i) {
      if (!std::isfinite(r.t[i]) || !r.gyro[i].allFinite() || !r.accel[i].allFinite()) std::abort();
      if (i > 0 && !(r.t[i] > r.t[i - 1])) std::abort();
    }
  });
}
