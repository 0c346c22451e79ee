// Simulates the paper's FOG IMU on the best6 design, averages each position,
// and prints the mean norms in true units against g and Earth rate.
#include <cstdio>

#include "strapcal/position_mean.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"

int main() {
  using namespace strapcal;
  const Site site = Site::At(43.88, 220.0);
  const ImuPreset imu = MakeImuPreset("paper-fog", 1);
  SimulationOptions o;
  o.dwell_s = 60;
  o.rate_hz = 100;
  Recording rec;
  SimulationTruth truth;
  const Session s = Simulate(imu, ProcedurePreset("best6", site.latitude_deg), site, o,
                             [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
                               rec.t.push_back(t);
                               rec.gyro.push_back(g);
                               rec.accel.push_back(a);
                             },
                             &truth);
  std::printf("position  |w| - Omega (deg/h)   |f| - g (ug)\n");
  for (const PositionMean& p : AveragePositions(rec, s, 1.0)) {
    const double dw = imu.truth.gyro.Input(p.gyro).norm() - site.earth_rate_radps;
    const double df = imu.truth.accel.Input(p.accel).norm() - site.gravity_mps2;
    std::printf("%-8s  %+18.5f  %+14.2f\n", p.label.c_str(), units::RadpsToDegph(dw), units::MpssToMicroG(df));
  }
  return 0;
}
