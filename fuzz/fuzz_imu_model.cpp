// libFuzzer target: IMU parameter JSON (truth.json, priors, --imu; ImuModelFromJsonText)
// and its validator (parameter_check.hpp): an accepted model has non-zero scale
// factors and gives finite outputs, well inside 2^53 counts, over its sensors' range.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/parameter_check.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    const strapcal::ImuModel m = strapcal::ImuModelFromJsonText(text, "fuzz/truth.json");
    for (int i = 0; i < 3; ++i)
      if (m.gyro.scale_factor(i) == 0 || m.accel.scale_factor(i) == 0) std::abort();
    const Eigen::Vector3d w = Eigen::Vector3d::Constant(strapcal::SensorRange(strapcal::Sensor::kGyro));
    const Eigen::Vector3d f = Eigen::Vector3d::Constant(strapcal::SensorRange(strapcal::Sensor::kAccel));
    for (const Eigen::Vector3d& y : {m.gyro.Output(w, f), m.accel.Output(f, f)})
      for (int i = 0; i < 3; ++i)
        if (!(std::abs(y(i)) < 9.007e15)) {
          std::fprintf(stderr, "accepted a model whose output %g saturates 2^53 counts\n", y(i));
          std::abort();
        }
  });
}
