// Tests of the accelerometer-gyro time offset correction (time_offset.hpp):
// the aligner exactly on signals linear interpolation reproduces, and the
// whole loop (calibrate a lagged recording, apply it) against the simulator's
// unlagged truth in rotation_integration_test.cpp.
#include "strapcal/time_offset.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

namespace strapcal {
namespace {

Recording Linear(std::size_t n, bool uneven) {
  Recording r;
  std::vector<double> t;
  std::vector<Eigen::Vector3d> g, a;
  double x = 0;
  for (std::size_t k = 0; k < n; ++k) {
    t.push_back(x);
    g.push_back(Eigen::Vector3d(1 + 2 * x, -3 * x, 0.5));
    a.push_back(Eigen::Vector3d(k, 0, 1));
    x += uneven ? 0.01 * (1 + 0.5 * (k % 3)) : 0.01;
  }
  r.t = std::move(t);
  r.gyro = std::move(g);
  r.accel = std::move(a);
  return r;
}

// The gyro is linear in time, so linear interpolation at t + δ is exact; the
// accelerometers and times are untouched; the ends take the nearest sample.
TEST(TimeOffset, AdvancesTheGyroChannelByTheOffsetExactlyOnALinearSignal) {
  for (bool uneven : {false, true})
    for (double d : {0.035, -0.022, 0.0}) {
      const Recording r = Linear(200, uneven);
      const Recording s = AlignGyro(r, d);
      ASSERT_EQ(s.size(), r.size());
      const double t_end = r.t[r.size() - 1];
      for (std::size_t k = 0; k < r.size(); ++k) {
        EXPECT_EQ(s.t[k], r.t[k]);
        EXPECT_EQ(s.accel[k], r.accel[k]);
        const double tau = std::clamp(r.t[k] + d, 0.0, t_end);
        const Eigen::Vector3d want(1 + 2 * tau, -3 * tau, 0.5);
        EXPECT_LT((s.gyro[k] - want).norm(), 1e-12) << "k " << k << " offset " << d;
        if (d == 0.0) EXPECT_EQ(s.gyro[k], r.gyro[k]);  // bit for bit
      }
    }
}

TEST(TimeOffset, IsAppliedOnlyWhenSignificantAtOnePercent) {
  TriadCalibration g;
  EXPECT_FALSE(SignificantTimeOffset(g));
  g.time_offset_s = 0.010;
  g.time_offset_sd_s = 0.005;  // 2 sigma
  EXPECT_FALSE(SignificantTimeOffset(g));
  g.time_offset_sd_s = 0.003;  // 3.3 sigma
  ASSERT_TRUE(SignificantTimeOffset(g));
  EXPECT_EQ(*SignificantTimeOffset(g), 0.010);
  g.time_offset_sd_s = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(SignificantTimeOffset(g));
}

}  // namespace
}  // namespace strapcal
