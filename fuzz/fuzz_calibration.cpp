// libFuzzer target: calibration result JSON (CalibrationFromJson) and its
// validator (parameter_check.hpp), and the file's "thermal" object
// (ThermalModelFromJsonText, what apply reads). What it accepts must be usable: every
// converged triad turns any output over its sensor's range into a finite
// input, and the result is written and read back without error.
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "fuzz_main.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/parameter_check.hpp"
#include "strapcal/thermal.hpp"

namespace {
void Check(const strapcal::TriadCalibration& t) {
  if (!t.converged()) return;
  const double r = strapcal::SensorRange(t.sensor);
  // Outputs of the inputs at the corners of the range cube: they must map back to finite inputs.
  for (int c = 0; c < 8; ++c) {
    Eigen::Vector3d u;
    for (int i = 0; i < 3; ++i) u(i) = (c >> i & 1 ? r : -r);
    const Eigen::Vector3d x = (Eigen::Matrix3d::Identity() + t.misalignment.value_or(Eigen::Matrix3d::Zero())) * u;
    Eigen::Vector3d y;
    for (int i = 0; i < 3; ++i)
      y(i) = t.scale_factor(i) * (x(i) + t.second_order.value_or(Eigen::Vector3d::Zero())(i) * x(i) * x(i)) + t.bias(i);
    if (!strapcal::CalibratedInput(t, y).allFinite()) {
      std::fprintf(stderr, "accepted a %s calibration whose inverse is not finite\n", strapcal::ToString(t.sensor));
      std::abort();
    }
  }
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return strapcal::fuzz::Run(data, size, [](const std::string& text) {
    // What it accepts, apply builds its corrector from.
    if (const auto thermal = strapcal::ThermalModelFromJsonText(text, "fuzz/result.json"))
      (void)strapcal::ThermalCorrector(*thermal);
    const strapcal::CalibrationResult r = strapcal::CalibrationFromJson(text, "fuzz/result.json");
    (void)r.BriefReport();
    if (r.gyro) Check(*r.gyro);
    if (r.accel) Check(*r.accel);
    const strapcal::CalibrationResult back = strapcal::CalibrationFromJson(strapcal::ToJson(r), "fuzz/written.json");
    (void)back;
  });
}
