// The sigma of the multi-pose gyro g-sensitivity G (issue 12, docs/theory.md §9.6):
// simulate a consumer IMU on random hand-set poses (a 40 s first rest, 6 s poses,
// tests/multi_pose_sim.hpp, the tests' session), calibrate each seed with `Calibrate`
// (multi-pose, G chosen and refitted), and print per seed z = (estimate - truth)/sigma
// of the 9 entries of G, truth in the calibrated accelerometer frame
// Q (I + E)^-1 G Q^-1 ("z(Q)"; "z(no Q)": against (I + E)^-1 G), then rms and worst z.
//
//   build/bench/gsens_sigma_study [SEED0 [SEEDS [LATITUDE_DEG|none [POSES]]]]
//   e.g. build/bench/gsens_sigma_study 11 20 45 30   (rms z 1.05 over 180 entries)
//   LATITUDE_DEG "none": calibrated with --gravity only (the latitude not known).
#include <Eigen/Dense>
#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <string>

#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/units.hpp"
#include "multi_pose_sim.hpp"

namespace strapcal {
namespace {

Eigen::Matrix3d Map(const TriadModel& m) {
  return (Eigen::Matrix3d::Identity() + m.misalignment).inverse() * m.scale_factor.cwiseInverse().asDiagonal();
}
Eigen::Matrix3d Map(const TriadCalibration& c) {
  const Eigen::Matrix3d E = c.misalignment.value_or(Eigen::Matrix3d::Zero());
  return (Eigen::Matrix3d::Identity() + E).inverse() * c.scale_factor.cwiseInverse().asDiagonal();
}


int Study(int seed0, int nseeds, const std::string& latitude, int poses) {
  double worst = 0, sum2 = 0;
  int n = 0;
  for (int seed = seed0; seed < seed0 + nseeds; ++seed) {
    const bool no_latitude = latitude == "none";
    const double lat = no_latitude ? 45 : std::atof(latitude.c_str());
    const Site site = Site::At(lat, 100);
    // The tests' session (tests/multi_pose_sim.hpp), seed for seed.
    const test::PoseSim sim = test::SimulatePoses("consumer", poses, static_cast<std::uint64_t>(seed), site);
    const Recording& rec = sim.rec;
    const SimulationTruth& truth = sim.truth;
    CalibrateOptions co;
    if (no_latitude) co.gravity_mps2 = site.gravity_mps2;
    else { co.latitude_deg = lat; co.height_m = 100; }
    const CalibrationResult r = Calibrate(rec, co);
    if (!r.gyro || !r.gyro->converged()) {
      std::printf("seed %d: %s\n", seed, r.message.c_str());
      continue;
    }
    if (!r.gyro->g_sensitivity) { std::printf("seed %d: G not chosen\n", seed); continue; }
    const TriadModel& tg = truth.imu.gyro;
    const Eigen::Matrix3d G0 = (Eigen::Matrix3d::Identity() + tg.misalignment).inverse() * tg.g_sensitivity;
    const Eigen::Matrix3d Q = Map(*r.accel) * Map(truth.imu.accel).inverse();
    const Eigen::Matrix3d GQ = Q * G0 * Q.inverse();
    const Eigen::Matrix3d& est = *r.gyro->g_sensitivity;
    const Eigen::Matrix3d& sd = *r.gyro->g_sensitivity_sd;
    std::string a, b;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) {
        const double z = (est(i, j) - GQ(i, j)) / sd(i, j);
        a += fmt::format("{:6.2f}", (est(i, j) - G0(i, j)) / sd(i, j));
        b += fmt::format("{:6.2f}", z);
        worst = std::max(worst, std::abs(z));
        sum2 += z * z;
        ++n;
      }
    {
      const Eigen::Vector3d ka = r.accel->scale_factor_sd.cwiseQuotient(r.accel->scale_factor).cwiseAbs();
      const double ea = r.accel->misalignment_sd ? r.accel->misalignment_sd->maxCoeff() : 0.0;
      const Eigen::Vector3d kg = r.gyro->scale_factor_sd.cwiseQuotient(r.gyro->scale_factor).cwiseAbs();
      const double eg = r.gyro->misalignment_sd ? r.gyro->misalignment_sd->maxCoeff() : 0.0;
      const double gmax = est.cwiseAbs().maxCoeff(), smin = sd.minCoeff();
      std::printf("  accel rel sd %.2g mis sd %.2g; gyro rel sd %.2g mis sd %.2g; |G|max*that/sdmin: accel %.3f gyro %.3f; b0 z %s\n",
                  ka.maxCoeff(), ea, kg.maxCoeff(), eg, gmax * std::max(ka.maxCoeff(), ea) / smin,
                  gmax * std::max(kg.maxCoeff(), eg) / smin,
                  fmt::format("{:.2f}", fmt::join(((r.gyro->bias - truth.gyro_session_bias).cwiseQuotient(r.gyro->bias_sd)).eval(), " ")).c_str());
    }
    std::printf("seed %d  z(no Q) %s\n        z(Q)    %s   sd diag %.3g %.3g %.3g  Qangle %.3g deg\n", seed,
                a.c_str(), b.c_str(), sd(0, 0), sd(1, 1), sd(2, 2),
                [&]{ Eigen::JacobiSVD<Eigen::Matrix3d> sv(Q, Eigen::ComputeFullU | Eigen::ComputeFullV); return Eigen::AngleAxisd(Eigen::Matrix3d(sv.matrixU() * sv.matrixV().transpose())).angle() / units::kDeg; }());
  }
  std::printf("worst |z| %.2f  rms z %.2f over %d\n", worst, std::sqrt(sum2 / std::max(n, 1)), n);
  return 0;
}

}  // namespace
}  // namespace strapcal

int main(int argc, char** argv) {
  const int seed0 = argc > 1 ? std::atoi(argv[1]) : 1, seeds = argc > 2 ? std::atoi(argv[2]) : 5;
  const std::string lat = argc > 3 ? argv[3] : "45";
  const int poses = argc > 4 ? std::atoi(argv[4]) : 30;
  return strapcal::Study(seed0, seeds, lat, poses);
}
