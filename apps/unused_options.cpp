#include "unused_options.hpp"

#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/session.hpp"

namespace strapcal::cli {

void RefuseGiven(const CLI::App& cmd, bool refuse, std::initializer_list<const char*> flags, const std::string& why) {
  if (!refuse) return;
  for (const char* f : flags)
    if (cmd.count(f) > 0) throw UsageError(fmt::format("{} has no effect here: {}; drop {}", f, why, f));
}

void RefuseContradiction(const CLI::App& cmd, bool refuse, std::initializer_list<const char*> flags,
                         const std::string& what) {
  if (!refuse) return;
  for (const char* f : flags)
    if (cmd.count(f) > 0) throw UsageError(fmt::format("{} contradicts {}, or drop {}", f, what, f));
}

void RefuseUnusedCalibrateOptions(const CLI::App& cmd, const CalibrateOptions& o, const std::string& session,
                                  bool own_recording) {
  const bool detected = session.empty();
  const auto proc = o.procedure;
  const bool ferraris = proc && *proc == RecordedProcedure::kFerraris;
  const bool maybe = proc && *proc == RecordedProcedure::kAuto;  // decided by the data: any path may follow
  // Which triads and which gyro path, as Calibrate() decides them (calibrate.cpp, Finish()).
  const SensorChoice sc = o.sensor == SensorChoice::kAuto
                              ? (o.method == Method::kRate ? SensorChoice::kGyro : SensorChoice::kBoth)
                              : o.sensor;
  GyroMethod gm = o.gyro_method;
  if (gm == GyroMethod::kAuto)
    gm = (detected && o.method != Method::kTiltAided) || ferraris ? GyroMethod::kRotationIntegration
                                                                   : GyroMethod::kMethod;
  const bool gyro = (sc == SensorChoice::kGyro || sc == SensorChoice::kBoth) && gm != GyroMethod::kNone;
  const bool accel = sc == SensorChoice::kAccel || sc == SensorChoice::kBoth;
  const bool rotation_integration = gyro && gm == GyroMethod::kRotationIntegration;
  const char* method = ToString(o.method);

  if (!detected) {
    RefuseGiven(cmd, true, {"--init", "--window", "--multipliers", "--min-duration", "--edge-trim", "--min-intervals"},
                "static detection is for a recording without a session; the session's windows say where the "
                "positions are");
    std::optional<Session> s;
    try {
      s = LoadSession(session);
    } catch (const Error&) {
      // An unreadable session fails later, with its own message.
    }
    if (s && s->site)
      RefuseContradiction(cmd, true, {"--latitude", "--height"},
                          fmt::format("the site of the session {} (latitude {:g} deg, height {:g} m): correct the site "
                                      "there (--gravity G gives a measured gravity)",
                                      s->source, s->site->latitude_deg, s->site->height_m));
    if (s && own_recording) {
      RefuseContradiction(cmd, true, {"--time-unit", "--gyro-unit", "--accel-unit"},
                          fmt::format("the units the session {} gives its recording (\"units\": time {}, gyro {}, "
                                      "accel {}): set them there",
                                      s->source, ToString(s->time_unit), ToString(s->gyro_unit), ToString(s->accel_unit)));
      RefuseContradiction(cmd, s->sample_rate_hz > 0, {"--rate"},
                          fmt::format("the session {} (sample_rate_hz = {:g}, times from its recording's time column): "
                                      "fix sample_rate_hz there",
                                      s->source, s->sample_rate_hz));
    }
  } else {
    RefuseGiven(cmd, true, {"--trim"},
                "it trims a session's windows; the rests of a recording without a session are found by static "
                "detection (--edge-trim trims them)");
  }
  const std::initializer_list<const char*> kSystematicFlags = {
      "--samples", "--frame", "--second-order", "--zupt-interval-s", "--rest-trim-s", "--min-rest-s", "--max-passes",
      "--zupt-noise-mps", "--max-sigma-ratio", "--prior-gyro-bias-sd-degph", "--prior-gyro-scale-factor-sd-ppm",
      "--prior-gyro-misalignment-sd-arcsec", "--prior-accel-bias-sd-ug", "--prior-accel-scale-factor-sd-ppm",
      "--prior-accel-misalignment-sd-arcsec", "--lever-arms", "--prior-lever-arm-sd-mm", "--trace"};
  if (o.method == Method::kSystematic) {
    RefuseGiven(cmd, !detected, {"--trim"}, "method systematic uses each static window whole, less --rest-trim-s at each end");
    RefuseGiven(cmd, detected, {"--init", "--min-intervals"},
                "method systematic detects rests from the quietest part of the recording, and needs only a few");
    RefuseGiven(cmd, true, {"--sensor", "--gyro-method", "--gyro-bias", "--accel-calibration"},
                "method systematic estimates both triads together in one navigation filter");
    RefuseGiven(cmd, true, {"--max-iterations", "--accept-weak-design"},
                "method systematic repeats its passes up to --max-passes, and names a term the sequence does not "
                "determine instead of solving it");
    RefuseGiven(cmd, true, {"--position-noise", "--placement-error-deg", "--turn-heading-sd"},
                "method systematic averages no positions and commands no attitudes: its noise comes from the prior's "
                "noise figures");
    RefuseGiven(cmd, true, {"--max-sigma"}, "method systematic checks each term against --max-sigma-ratio instead");
    return;
  }
  RefuseGiven(cmd, true, kSystematicFlags, fmt::format("it is an option of --method systematic, not of {}", method));
  const bool gravity_used = detected || accel || o.method == Method::kTiltAided ||
                            (rotation_integration && !o.accel_calibration);
  RefuseGiven(cmd, !gravity_used, {"--gravity"},
              fmt::format("method {} calibrates only the gyros here (by Earth rate), which do not use gravity", method));
  const bool norm = IsNormMethod(o.method) && !ferraris;
  RefuseGiven(cmd, !norm && !maybe, {"--max-iterations"},
              ferraris ? std::string("the ferraris procedure solves by known attitude and rotation integration, "
                                     "which do not iterate under this limit")
                       : fmt::format("method {} is solved in closed form; --max-iterations limits the norm methods "
                                     "(norm-iterative, norm-lm, tilt-aided)", method));
  RefuseGiven(cmd, !rotation_integration && !maybe, {"--gyro-bias"},
              gyro ? fmt::format("the gyros are calibrated by method {} here, not by rotation integration (give "
                                 "--gyro-method rotation-integration for that)", method)
                   : std::string("no gyro calibration is asked for (--sensor accel or --gyro-method none)"));
  const bool accel_cal_used = gyro && (o.method == Method::kTiltAided || rotation_integration);
  RefuseGiven(cmd, !accel_cal_used && !maybe, {"--accel-calibration"},
              fmt::format("it gives the gravity directions to tilt-aided and to rotation integration; method {} "
                          "{}", method,
                          gyro ? "calibrates the gyros without it here" : "calibrates no gyros here"));
  RefuseGiven(cmd, !ferraris && !maybe, {"--turn-heading-sd"},
              "it weighs the whole turns of the ferraris procedure (--procedure ferraris or auto)");
  RefuseGiven(cmd, o.method == Method::kRate, {"--max-sigma"},
              "the rate method's terms come from its turns, not its rests (sigma_target.hpp checks rest methods)");
}

}  // namespace strapcal::cli
