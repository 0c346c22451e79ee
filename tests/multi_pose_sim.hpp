#pragma once
// The hand-set multi-pose session of the rotation-integration tests (imu_tk's
// procedure): a 40 s first rest, then `n` random poses of 6 s, simulated at
// 100 Hz with 60 deg/s slews of 3 s at least and 1 deg placement error. Shared
// by tests and bench/gsens_sigma_study.cpp, so that the study sees the tests'
// sessions seed for seed. Header-only, no GoogleTest.
#include <Eigen/Core>
#include <cstdint>
#include <fmt/format.h>
#include <string>
#include <vector>

#include "strapcal/imu_presets.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/simulator.hpp"
#include "test_util.hpp"

namespace strapcal::test {

/// 40 s first rest, then `n` random poses of 6 s (random rotations drawn in
/// test::RandomRotation's fixed order).
inline Procedure RandomPoses(int n, std::uint64_t seed) {
  Rng rng(seed);
  Procedure p{"random-poses", {}};
  for (int k = 0; k <= n; ++k) {
    ProcedureStep s;
    s.kind = ProcedureStep::Kind::kStatic;
    s.label = fmt::format("p{:02d}", k);
    s.c_b_n = RandomRotation(rng);
    s.duration_s = k == 0 ? 40 : 6;
    p.steps.push_back(s);
  }
  return p;
}

struct PoseSim {
  Recording rec;
  SimulationTruth truth;
};

/// The preset `imu` (seeded by `seed`) on RandomPoses(poses, seed) at `site`;
/// the gyro column delayed by `lag_samples` whole samples (the gyro at t shows
/// the rate of t - lag).
inline PoseSim SimulatePoses(const std::string& imu, int poses, std::uint64_t seed, const Site& site,
                             int lag_samples = 0) {
  PoseSim s;
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = 100;
  o.slew_rate_deg_s = 60;
  o.min_slew_s = 3;
  o.placement_error_deg = 1.0;
  std::vector<Eigen::Vector3d> gyro;
  Simulate(MakeImuPreset(imu, seed), RandomPoses(poses, seed), site, o,
           [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
             s.rec.t.push_back(t);
             gyro.push_back(g);
             s.rec.accel.push_back(a);
           },
           &s.truth);
  for (std::size_t i = 0; i < gyro.size(); ++i)
    s.rec.gyro.push_back(gyro[i >= static_cast<std::size_t>(lag_samples) ? i - lag_samples : 0]);
  return s;
}

}  // namespace strapcal::test
