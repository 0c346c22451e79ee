#pragma once
// The calibration run behind `strapcal calibrate`, shared with `strapcal demo`.
#include <optional>
#include <string>

#include "strapcal/calibration_result.hpp"

namespace strapcal::cli {

struct CalibrateArgs {
  std::string dir, method, sensor = "auto", model, prior, out, failure_out;
  std::string accel_calibration;  ///< tilt-aided: accelerometers calibrated elsewhere
  std::optional<double> gravity;
  double trim_s = 2.0;
  int max_iterations = 0;  ///< 0: the method's default
  bool force = false, quiet = false, brief = false;
};

/// Loads the session in `args.dir`, averages its positions and runs the method.
CalibrationResult RunCalibration(const CalibrateArgs& args);

}  // namespace strapcal::cli
