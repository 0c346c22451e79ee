// Calibrates a simulated recording through calibrate.hpp, the way a front end
// does: the samples as arrays (a Recording), the windows as a Session, the
// options as CalibrateOptions; then the result's status, its reports, and the
// errors against truth in sigma.
#include <cstdio>

#include "strapcal/calibrate.hpp"
#include "strapcal/simulator.hpp"

int main() {
  using namespace strapcal;
  const Site site = Site::At(43.88, 220.0);
  const ImuPreset imu = MakeImuPreset("paper-fog", 3);
  SimulationOptions so;
  so.dwell_s = 60;
  so.rate_hz = 50;
  Recording rec;  // e.g. filled from numpy arrays in Python
  SimulationTruth truth;
  const Session session = Simulate(imu, ProcedurePreset("paper24", site.latitude_deg), site, so,
                                   [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                                     rec.t.push_back(t);
                                     rec.gyro.push_back(g);
                                     rec.accel.push_back(a);
                                   },
                                   &truth);
  CalibrateOptions o;
  o.method = Method::kNormLM;
  o.model = "m6";
  const CalibrationResult r = Calibrate(session, rec, o);
  if (r.status != CalibrationStatus::kConverged) {
    std::printf("%s: %s\n", ToString(r.status), r.message.c_str());
    return 1;
  }
  std::printf("%s", r.BriefReport().c_str());
  for (const auto* t : {&*r.gyro, &*r.accel}) {
    const TriadModel& tr = t->sensor == Sensor::kGyro ? truth.imu.gyro : truth.imu.accel;
    const Eigen::Vector3d b = t->sensor == Sensor::kGyro ? truth.gyro_session_bias : truth.accel_session_bias;
    for (int i = 0; i < 3; ++i)
      std::printf("%s %c: K error %+.2f sigma, B error %+.2f sigma\n", ToString(t->sensor), "xyz"[i],
                  (t->scale_factor(i) - tr.scale_factor(i)) / t->scale_factor_sd(i), (t->bias(i) - b(i)) / t->bias_sd(i));
  }
  return 0;
}
