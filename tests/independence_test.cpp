// Checks built independently of the code they test: hand-written gravity and
// Earth-rate vectors, the trim at the ends of a detected interval to the
// sample, and the rotation-integration covariance against a Jacobian by
// finite differences of the public IntegrateRotation.
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/rotation_integration.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/static_detector.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

TEST(Independence, SiteGivesTheHandWrittenSpecificForceAndEarthRateInEnu) {
  Site s;
  s.latitude_deg = 30.0;
  s.gravity_mps2 = 9.80;
  s.earth_rate_radps = 7.2921150e-5;
  // At rest the accelerometers sense the reaction to gravity: up, +g on the U axis.
  const Eigen::Vector3d f = s.SpecificForceEnu(), w = s.EarthRateEnu();
  EXPECT_EQ(f, Eigen::Vector3d(0.0, 0.0, 9.80));
  EXPECT_NEAR(w.x(), 0.0, 1e-20);
  EXPECT_NEAR(w.y(), 7.2921150e-5 * 0.8660254037844386, 1e-18);
  EXPECT_NEAR(w.z(), 7.2921150e-5 * 0.5, 1e-18);
  s.latitude_deg = -45.0;  // southern hemisphere: the vertical component points down
  EXPECT_NEAR(s.EarthRateEnu().z(), -7.2921150e-5 * 0.7071067811865476, 1e-18);
  EXPECT_GT(s.EarthRateEnu().y(), 0.0);
}

TEST(Independence, KnownAttitudeOnSixHandMadePositionsGivesTheClosedFormScaleFactorSign) {
  // z up reads +g on z: y_z = B + K g; z down: B - K g. No simulator, no sensor model.
  Site site;
  site.latitude_deg = 30.0;
  site.gravity_mps2 = 9.80;
  const double K = -1900.0, B = 12.0;
  std::vector<PositionMean> pos;
  const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
  std::vector<Eigen::Matrix3d> att;
  // C_b^n: body axis a up (+U) or down.
  for (int a = 0; a < 3; ++a)
    for (int s : {1, -1}) {
      Eigen::Matrix3d c;
      const int b = (a + 1) % 3, d = (a + 2) % 3;
      c.col(a) = s * I.col(2);                 // body axis a along +U or -U
      c.col(b) = I.col(0);                     // the next one east
      c.col(d) = c.col(a).cross(c.col(b));     // right-handed (a, b, d cyclic)
      att.push_back(c);
    }
  for (std::size_t k = 0; k < att.size(); ++k) {
    PositionMean p;
    p.label = fmt::format("p{}", k);
    p.n_samples = 100;
    p.c_b_n = att[k];
    Eigen::Vector3d u = Eigen::Vector3d::Zero();
    for (int a = 0; a < 3; ++a) u(a) = att[k](2, a) * 9.80;  // the U row of C_b^n: body axes' up components
    p.accel = Eigen::Vector3d::Constant(B) + K * u;
    p.accel_sem = Eigen::Vector3d::Constant(0.1);
    pos.push_back(p);
  }
  KnownAttitudeOptions o;
  o.model = KnownAttitudeModel::kBiasScale;
  const KnownAttitudeResult r = KnownAttitudeCalibrate(pos, site, o);
  ASSERT_TRUE(r.calibration.converged()) << r.calibration.message;
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(r.calibration.scale_factor(i), K, 1e-9 * std::abs(K)) << i;
    EXPECT_NEAR(r.calibration.bias(i), B, 1e-9) << i;
  }
}

TEST(Independence, FlickerFloorIsAddedInQuadratureAsDocumentedTimes1Point38Times0Point664B) {
  // docs/theory.md §10: floor = 1.38 · 0.664 · B · |K| (counts), added in quadrature to each SEM.
  ImuModel spec;
  spec.gyro.scale_factor = Eigen::Vector3d(2e7, -2e7, 1e7);
  spec.gyro.bias_instability = Eigen::Vector3d(1e-8, 2e-8, 3e-8);
  spec.accel.scale_factor = Eigen::Vector3d(-1900, 1900, 2000);
  spec.accel.bias_instability = Eigen::Vector3d::Constant(5e-5);
  std::vector<StaticInterval> iv(1);
  iv[0].mean.gyro_sem = Eigen::Vector3d(0.3, 0.4, 0.0);
  iv[0].mean.accel_sem = Eigen::Vector3d(0.1, 0.0, 0.2);
  AddFlickerFloor(&iv, spec);
  for (int i = 0; i < 3; ++i) {
    const double fg = 1.38 * 0.664 * spec.gyro.bias_instability(i) * std::abs(spec.gyro.scale_factor(i));
    const double fa = 1.38 * 0.664 * 5e-5 * std::abs(spec.accel.scale_factor(i));
    const double g0[3] = {0.3, 0.4, 0.0}, a0[3] = {0.1, 0.0, 0.2};
    EXPECT_NEAR(iv[0].mean.gyro_sem(i), std::hypot(g0[i], fg), 1e-12) << i;
    EXPECT_NEAR(iv[0].mean.accel_sem(i), std::hypot(a0[i], fa), 1e-12) << i;
  }
}

// 100 Hz accelerometer record: rests of `dwell` s joined by 3 s of strong
// shaking (a jump of 300 counts from the first moving sample; noise 3 counts).
struct Rests {
  Recording rec;
  std::vector<std::pair<std::size_t, std::size_t>> idx;  // [first, last] sample of each rest
};
Rests Synthetic(int poses, double init, double dwell) {
  Rests s;
  Rng rng(17);
  std::size_t k = 0;
  auto add = [&](int samples, const Eigen::Vector3d& f, bool moving) {
    const std::size_t k0 = k;
    for (int i = 0; i < samples; ++i, ++k) {
      const double t = 0.01 * static_cast<double>(k);
      Eigen::Vector3d a = 32768 * Eigen::Vector3d::Ones() + 400 * f +
                          3 * test::GaussianVector(rng);
      if (moving) a += Eigen::Vector3d(300 + 200 * std::sin(7 * t), 300 * std::cos(5 * t), 300);
      s.rec.t.push_back(t);
      s.rec.accel.push_back(a);
      s.rec.gyro.push_back(Eigen::Vector3d::Constant(32768));
    }
    if (!moving) s.idx.push_back({k0, k - 1});
  };
  add(static_cast<int>(init * 100), Eigen::Vector3d(0, 0, 9.8), false);
  for (int p = 0; p < poses; ++p) {
    add(300, Eigen::Vector3d::Zero(), true);
    const double az = 0.7 * p, el = std::sin(1.3 * p);
    add(static_cast<int>(dwell * 100),
        9.8 * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)), false);
  }
  add(300, Eigen::Vector3d::Zero(), true);
  return s;
}

TEST(StaticDetectorEdges, DropsHalfAWindowPlusTheTrimAtEachEndToWithinTwoSamples) {
  const Rests s = Synthetic(16, 30, 6);
  for (double trim : {0.0, 0.25, 1.0}) {
    StaticDetectorOptions o;
    o.trim_s = trim;
    o.min_intervals = 12;
    const StaticDetection d = DetectStatic(s.rec, o);
    ASSERT_EQ(d.intervals.size(), s.idx.size()) << "trim " << trim;
    const std::size_t h = static_cast<std::size_t>(o.window_samples / 2);  // 50 samples = 0.5 s
    const std::size_t drop = h + static_cast<std::size_t>(std::lround(trim * 100));
    for (std::size_t k = 0; k < s.idx.size(); ++k) {
      // The first interval starts at the record's start (the window is clipped there).
      if (k > 0) {
        EXPECT_GE(d.intervals[k].i0, s.idx[k].first + drop - 2) << "trim " << trim << " rest " << k;
        EXPECT_LE(d.intervals[k].i0, s.idx[k].first + drop + 2) << "trim " << trim << " rest " << k;
      }
      // i1 is one past the last sample kept.
      if (k + 1 < s.idx.size()) {
        EXPECT_GE(d.intervals[k].i1 - 1 + drop, s.idx[k].second - 2) << "trim " << trim << " rest " << k;
        EXPECT_LE(d.intervals[k].i1 - 1 + drop, s.idx[k].second + 2) << "trim " << trim << " rest " << k;
      }
      EXPECT_EQ(d.intervals[k].mean.n_samples, d.intervals[k].i1 - d.intervals[k].i0);
    }
  }
}

// Rotation integration: its reported covariance s²(JᵀJ)⁻¹, mapped to K and E,
// equals the one from a Jacobian by central differences of the residuals
// R(M)ᵀv0 − v1 computed here with the public IntegrateRotation.
TEST(RotationIntegrationJacobian, ReportedSigmaEqualsTheFiniteDifferenceCovariance) {
  SimulationOptions so;
  so.seed = 9;
  so.rate_hz = 100;
  so.slew_rate_deg_s = 60;
  so.min_slew_s = 3;
  so.placement_error_deg = 1.0;
  Rng rng(9);
  Procedure proc{"random-poses", {}};
  for (int k = 0; k <= 20; ++k) {
    ProcedureStep st;
    st.kind = ProcedureStep::Kind::kStatic;
    st.label = fmt::format("p{:02d}", k);
    st.c_b_n = test::RandomRotation(rng);
    st.duration_s = k == 0 ? 40 : 6;
    proc.steps.push_back(st);
  }
  Recording rec;
  SimulationTruth truth;
  Simulate(MakeImuPreset("mems", 9), proc, Site::At(45, 100), so,
           [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
             rec.t.push_back(t);
             rec.gyro.push_back(g);
             rec.accel.push_back(a);
           },
           &truth);
  StaticDetectorOptions dop;
  dop.init_s = 30;
  dop.reference = truth.site.gravity_mps2;
  const StaticDetection det = DetectStatic(rec, dop);
  std::vector<PositionMean> means;
  for (const auto& iv : det.intervals) means.push_back(iv.mean);
  NormOptions no;
  no.model = NormModel::kM9;
  const TriadCalibration accel = NormLM(Sensor::kAccel, means, truth.site.gravity_mps2,
                                        EllipsoidPrior(Sensor::kAccel, means, truth.site.gravity_mps2), no);
  RotationIntegrationOptions ro;
  ro.bias = GyroBiasMode::kRestInterpolated;
  const TriadCalibration g = RotationIntegrationGyro(rec, det.intervals, accel, ro);
  ASSERT_TRUE(g.converged()) << g.message;

  // p = M row-major, M = (I + E)⁻¹ diag(1/K).
  const Eigen::Matrix3d E = g.misalignment.value_or(Eigen::Matrix3d::Zero());
  const Eigen::Matrix3d M = (Eigen::Matrix3d::Identity() + E).inverse() * g.scale_factor.cwiseInverse().asDiagonal();
  const auto& iv = det.intervals;
  const int T = static_cast<int>(iv.size()) - 1;
  auto residuals = [&](const Eigen::VectorXd& p) {
    Eigen::Matrix3d m;
    for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = p(i);
    Eigen::VectorXd r(3 * T);
    for (int k = 0; k < T; ++k) {
      const Eigen::Vector3d v0 = CalibratedInput(accel, iv[k].mean.accel).normalized();
      const Eigen::Vector3d v1 = CalibratedInput(accel, iv[k + 1].mean.accel).normalized();
      const Eigen::Matrix3d R = IntegrateRotation(rec, iv[k].i1 - 1, iv[k + 1].i0, m, iv[k].mean.gyro, iv[k + 1].mean.gyro);
      r.segment<3>(3 * k) = R.transpose() * v0 - v1;
    }
    return r;
  };
  Eigen::VectorXd p(9);
  for (int i = 0; i < 9; ++i) p(i) = M(i / 3, i % 3);
  const Eigen::VectorXd r0 = residuals(p);
  Eigen::MatrixXd J(3 * T, 9);
  const double scale = M.diagonal().cwiseAbs().maxCoeff();
  for (int i = 0; i < 9; ++i) {
    const double h = 1e-6 * scale;
    Eigen::VectorXd pp = p, pm = p;
    pp(i) += h;
    pm(i) -= h;
    J.col(i) = (residuals(pp) - residuals(pm)) / (2 * h);
  }
  const double s2 = r0.squaredNorm() / (2 * T - 9);
  const Eigen::MatrixXd Cp = s2 * (J.transpose() * J).inverse();
  // q = [K_x, K_y, K_z, E_xy, E_xz, E_yx, E_yz, E_zx, E_zy] of M⁻¹, and its Jacobian G.
  auto reported = [](const Eigen::VectorXd& x) {
    Eigen::Matrix3d m;
    for (int i = 0; i < 9; ++i) m(i / 3, i % 3) = x(i);
    const Eigen::Matrix3d mi = m.inverse();
    Eigen::VectorXd q(9);
    int k = 3;
    for (int i = 0; i < 3; ++i) q(i) = mi(i, i);
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        if (i != j) q(k++) = mi(i, j) / mi(i, i);
    return q;
  };
  Eigen::MatrixXd G(9, 9);
  for (int i = 0; i < 9; ++i) {
    const double h = 1e-7 * scale;
    Eigen::VectorXd pp = p, pm = p;
    pp(i) += h;
    pm(i) -= h;
    G.col(i) = (reported(pp) - reported(pm)) / (2 * h);
  }
  const Eigen::MatrixXd Cq = G * Cp * G.transpose();
  // Central differences with h = 1e-6 of the scale agree to ~1e-8 here (7.6e-9: their own
  // error); the analytic Jacobian must match to 1e-7. A factor-order error in the per-step chain
  // rule (R·Jr vs Jr·R) is second order at 100 Hz but moves the sigma by 6.9e-7.
  const double tol = 1e-7;
  double worst = 0;
  for (int i = 0; i < 3; ++i) {
    worst = std::max(worst, std::abs(g.scale_factor_sd(i) / std::sqrt(Cq(i, i)) - 1));
    EXPECT_NEAR(g.scale_factor_sd(i), std::sqrt(Cq(i, i)), tol * std::sqrt(Cq(i, i))) << "K " << i;
  }
  int k = 3;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) {
        worst = std::max(worst, std::abs((*g.misalignment_sd)(i, j) / std::sqrt(Cq(k, k)) - 1));
        EXPECT_NEAR((*g.misalignment_sd)(i, j), std::sqrt(Cq(k, k)), tol * std::sqrt(Cq(k, k))) << "E " << i << j;
        ++k;
      }
  std::printf("largest relative difference of the reported sigma from the finite-difference one: %.2e\n", worst);
  // The fit is at the minimum: the finite-difference gradient Jᵀr vanishes relative to |J||r|.
  EXPECT_LT((J.transpose() * r0).norm(), 1e-3 * J.norm() * r0.norm());
}

}  // namespace
}  // namespace strapcal
