// Tests of procedure recognition (procedure_recognition.hpp) and of the
// calibration of recordings by procedure (calibrate.hpp, options.procedure),
// against the simulator's truth.
#include "strapcal/procedure_recognition.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fmt/format.h>
#include <fstream>
#include <functional>
#include <iostream>

#include "strapcal/calibrate.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/units.hpp"
#include "simulated_session.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

using Sim = test::SimulatedSession;

Sim SimulateProcedure(const std::string& procedure, const std::string& imu, std::uint64_t seed, double rate_hz = 100) {
  SimulationOptions o;
  o.seed = seed;
  o.rate_hz = rate_hz;
  const Site site = Site::At(45, 100);
  return test::SimulateSession(MakeImuPreset(imu, seed), ProcedurePreset(procedure, 45), site, o);
}

CalibrateOptions ByProcedure(RecordedProcedure p = RecordedProcedure::kAuto) {
  CalibrateOptions o;
  o.procedure = p;
  o.latitude_deg = 45;
  o.height_m = 100;
  return o;
}

// Counts how many of the checks fall outside k reported sigma, k the
// Bonferroni bound for the test's number of checks (test_util.hpp SigmaBound).
struct SigmaChecks {
  explicit SigmaChecks(int checks) : k(strapcal::test::SigmaBound(checks)) {}
  double k;
  int n = 0, outside = 0;
  double worst = 0;
  std::string worst_name;
  void Check(const std::string& name, double est, double truth, double sd) {
    ++n;
    const double z = sd > 0 ? std::abs(est - truth) / sd : std::numeric_limits<double>::infinity();
    if (z > worst) worst = z, worst_name = name;
    if (z > k) {
      ++outside;
      ADD_FAILURE() << name << ": estimate " << est << ", truth " << truth << ", " << z << " sigma (sd " << sd << ")";
    }
  }
};

TEST(ProcedureRecognition, RecognisesASimulatedFerrarisRecording) {
  const Sim s = SimulateProcedure("ferraris", "mems", 1);
  const CalibrationResult r = Calibrate(s.rec, ByProcedure());
  ASSERT_TRUE(r.procedure);
  EXPECT_EQ(r.procedure->name, "ferraris");
  EXPECT_TRUE(r.procedure->recognized);
  EXPECT_NE(r.procedure->reason.find("6 of the 6 faces"), std::string::npos) << r.procedure->reason;
  EXPECT_EQ(r.method, "ferraris");
  ASSERT_TRUE(r.gyro && r.accel);
  EXPECT_EQ(r.gyro->turns.size(), 3u);
}

TEST(ProcedureRecognition, RecognisesASimulatedMultiPoseRecording) {
  const Sim s = SimulateProcedure("multi-pose", "mems", 2);
  const CalibrationResult r = Calibrate(s.rec, ByProcedure());
  ASSERT_TRUE(r.procedure);
  EXPECT_EQ(r.procedure->name, "multi-pose") << r.procedure->reason;
  ASSERT_TRUE(r.gyro && r.accel);
  EXPECT_TRUE(r.gyro->converged()) << r.gyro->message;
}

TEST(ProcedureRecognition, RecognisesTheSixRestsOfASimulatedFog) {
  const Sim s = SimulateProcedure("six-rest", "paper-fog", 3, 50);
  StaticDetectorOptions det;
  det.init_s = 0;
  det.criterion_model = "m6";
  det.min_intervals = 6;
  det.reference = s.truth.site.gravity_mps2;
  det.criterion_model = "stable";
  const auto rests = TrimToGyroRest(s.rec, DetectStatic(s.rec, det).intervals);
  const ProcedureRecognition pr = RecognizeProcedure(s.rec, rests);
  EXPECT_EQ(pr.procedure, RecordedProcedure::kSixRest) << pr.BriefReport();
  EXPECT_EQ(pr.faces.size(), 6u);
}

// The paper's six FOG rests recorded without a session: the rests detected,
// widened to their still spans less the session's 2 s trim (and cut to where
// the gyros are still), lie inside the true rests and cover nearly all of the
// session's windows, and norm-iterative on them gives the session run's
// estimates within 0.2 of its sigma.
TEST(SixRestCalibration, NormIterativeOnDetectedRestsMatchesTheSessionRunWithinAFifthOfASigma) {
  double worst = 0;
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    const Sim s = SimulateProcedure("six-rest", "paper-fog", seed, 50);
    Prior prior;
    prior.gyro = s.session.nominal->gyro;
    prior.accel = s.session.nominal->accel;
    // The rests themselves, as calibrate finds them, against the true windows.
    StaticDetectorOptions det;
    det.init_s = 0;
    det.min_intervals = 6;
    det.reference = s.truth.site.gravity_mps2;
    det.criterion_model = "stable";
    const auto rests = TrimToGyroRest(s.rec, WidenToStillSpan(s.rec, DetectStatic(s.rec, det).intervals, det, 2.0));
    ASSERT_EQ(rests.size(), s.session.positions.size()) << "seed " << seed;
    for (std::size_t k = 0; k < rests.size(); ++k) {
      const auto& p = s.session.positions[k];
      const double a = s.rec.t[rests[k].i0], b = s.rec.t[rests[k].i1 - 1];
      EXPECT_GE(a, p.start_s) << "seed " << seed << " rest " << k << ": starts in the motion before";
      EXPECT_LE(b, p.end_s) << "seed " << seed << " rest " << k << ": ends in the motion after";
      EXPECT_GT(b - a, 0.99 * (p.end_s - p.start_s - 4)) << "seed " << seed << " rest " << k << ": [" << a << ", " << b
                                                          << "] of [" << p.start_s << ", " << p.end_s << "]";
    }
    CalibrateOptions o = ByProcedure();
    o.method = Method::kNormIterative;
    const CalibrationResult r = Calibrate(s.rec, o, prior);
    ASSERT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
    ASSERT_TRUE(r.procedure);
    EXPECT_EQ(r.procedure->name, "six-rest");
    EXPECT_TRUE(r.procedure->recognized);
    CalibrateOptions os;
    os.method = Method::kNormIterative;
    const CalibrationResult ref = Calibrate(s.session, s.rec, os, prior);
    ASSERT_EQ(ref.status, CalibrationStatus::kConverged) << ref.message;
    for (const auto& [c, e] : {std::pair{&*r.gyro, &*ref.gyro}, std::pair{&*r.accel, &*ref.accel}})
      for (int i = 0; i < 3; ++i) {
        const double zk = std::abs(c->scale_factor(i) - e->scale_factor(i)) / e->scale_factor_sd(i);
        const double zb = std::abs(c->bias(i) - e->bias(i)) / e->bias_sd(i);
        worst = std::max({worst, zk, zb});
        EXPECT_LT(zk, 0.2) << "seed " << seed << " " << ToString(c->sensor) << " K" << i;
        EXPECT_LT(zb, 0.2) << "seed " << seed << " " << ToString(c->sensor) << " B" << i;
      }
  }
  std::cout << "[ six-rest ] largest |detected - session| over 5 seeds: " << worst << " sigma\n";
}

// Ferraris on a simulated MEMS: every parameter within the nσ bound for the
// number of checks of truth over five seeds, and each whole turn, calibrated,
// within the bound for 15 turns of the angle it really turned.
TEST(FerrarisCalibration, RecoversEveryParameterOfSimulatedMemsImusWithinTheirReportedSigma) {
  SigmaChecks c(5 * 3 * 8);  // 5 seeds, 3 axes: accel K, B, K2, 2 E; gyro K, 2 E
  const double turn_bound = strapcal::test::SigmaBound(15);
  int turns = 0, turns_outside = 0;
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const Sim s = SimulateProcedure("ferraris", "mems", seed);
    // The datasheet values: their noise specification gives each rest's mean
    // the flicker floor that 8 s of batch means cannot see (position_mean.hpp).
    const ImuPreset preset = MakeImuPreset("mems", seed);
    const Prior prior{preset.nominal.gyro, preset.nominal.accel, "mems datasheet"};
    const CalibrationResult r = Calibrate(s.rec, ByProcedure(RecordedProcedure::kFerraris), prior);
    ASSERT_EQ(r.status, CalibrationStatus::kConverged) << r.message;
    ASSERT_TRUE(r.gyro && r.accel);
    const TriadModel& ta = s.truth.imu.accel;
    const TriadModel& tg = s.truth.imu.gyro;
    const TriadCalibration& a = *r.accel;
    const TriadCalibration& g = *r.gyro;
    for (int i = 0; i < 3; ++i) {
      const std::string ax(1, "xyz"[i]);
      c.Check(fmt::format("seed {} accel K_{}", seed, ax), a.scale_factor(i), ta.scale_factor(i), a.scale_factor_sd(i));
      c.Check(fmt::format("seed {} accel B_{}", seed, ax), a.bias(i), s.truth.accel_session_bias(i), a.bias_sd(i));
      ASSERT_TRUE(a.second_order && a.second_order_sd);
      c.Check(fmt::format("seed {} accel K2_{}", seed, ax), (*a.second_order)(i), ta.second_order(i),
              (*a.second_order_sd)(i));
      c.Check(fmt::format("seed {} gyro K_{}", seed, ax), g.scale_factor(i), tg.scale_factor(i), g.scale_factor_sd(i));
      for (int j = 0; j < 3; ++j) {
        if (i == j) continue;
        c.Check(fmt::format("seed {} accel E_{}{}", seed, ax, "xyz"[j]), (*a.misalignment)(i, j), ta.misalignment(i, j),
                (*a.misalignment_sd)(i, j));
        c.Check(fmt::format("seed {} gyro E_{}{}", seed, ax, "xyz"[j]), (*g.misalignment)(i, j), tg.misalignment(i, j),
                (*g.misalignment_sd)(i, j));
      }
    }
    // The rests are the procedure's nine static steps, in order; a whole turn
    // joins step k to k+1 and really turned 360 deg plus its miss.
    ASSERT_EQ(r.positions.size(), s.truth.c_b_n_true.size());
    for (const TurnCheck& t : g.turns) {
      const int k = std::stoi(t.label.substr(1, 2)) - 1;
      const Eigen::AngleAxisd miss(Eigen::Matrix3d(s.truth.c_b_n_true[k].transpose() * s.truth.c_b_n_true[k + 1]));
      const double truth = 2 * units::kPi * t.whole_turns + t.axis.dot(miss.angle() * miss.axis());
      ++turns;
      const double z = std::abs(t.angle_rad - truth) / t.angle_sd_rad;
      std::printf("seed %d turn %s: calibrated %.4f deg, true %.4f deg, sd %.4f deg (%.2f sigma)\n",
                  static_cast<int>(seed), t.label.c_str(), t.angle_rad / units::kDeg, truth / units::kDeg,
                  t.angle_sd_rad / units::kDeg, z);
      if (z > turn_bound) ++turns_outside;
    }
  }
  std::printf("%d parameter checks, %d outside %.2f sigma; worst %.2f sigma (%s); %d turns, %d outside %.2f sigma\n",
              c.n, c.outside, c.k, c.worst, c.worst_name.c_str(), turns, turns_outside, turn_bound);
  EXPECT_EQ(c.n, 5 * 3 * 8);
  EXPECT_EQ(turns, 15);
  EXPECT_EQ(turns_outside, 0);
}

// Held-out rests: the accelerometers fitted (second order, known attitude) on
// the six faces alone, the three rests after the whole turns (the same faces,
// a turn later) left out; on those, the calibrated norm is within 3 sigma of g,
// sigma from the rest's mean (with the datasheet's flicker floor) and the
// fit's covariance along that face's input.
TEST(FerrarisCalibration, TheCalibratedAccelerometerNormOnHeldOutRestsIsGWithinThreeSigma) {
  int n = 0, outside3 = 0;
  double worst = 0;
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const Sim s = SimulateProcedure("ferraris", "mems", seed);
    const ImuPreset preset = MakeImuPreset("mems", seed);
    const double g = s.truth.site.gravity_mps2;
    // The rests as calibrate --procedure finds them.
    StaticDetectorOptions det;
    det.init_s = 0;
    det.criterion_model = "m6";
    det.min_intervals = 6;
    det.reference = g;
    std::vector<StaticInterval> rests = TrimToGyroRest(s.rec, DetectStatic(s.rec, det).intervals);
    AddFlickerFloor(&rests, preset.nominal);
    ProcedureRecognitionOptions po;
    po.accel_prior = preset.nominal.accel;
    const ProcedureRecognition pr = RecognizeProcedure(s.rec, rests, po);
    ASSERT_EQ(rests.size(), 9u) << "seed " << seed;
    std::vector<PositionMean> fit, held;
    std::vector<int> held_axis;
    for (std::size_t k = 0; k < rests.size(); ++k) {
      PositionMean m = rests[k].mean;
      m.c_b_n = OrientationFromLetters(AxisUpLetters(pr.faces[k].axis, pr.faces[k].up));
      if (k % 3 == 1) {  // zup-turned, xup-turned, yup-turned
        held.push_back(m);
        held_axis.push_back(pr.faces[k].axis);
      } else {
        fit.push_back(m);
      }
    }
    KnownAttitudeOptions ko;
    ko.model = KnownAttitudeModel::kSecondOrder;
    const TriadCalibration c = KnownAttitudeCalibrate(fit, s.truth.site, ko).calibration;
    ASSERT_TRUE(c.converged()) << c.message;
    for (std::size_t h = 0; h < held.size(); ++h) {
      const int i = held_axis[h];
      const double norm = CalibratedInput(c, held[h].accel).norm();
      // The predicted output of axis i on its face depends on bias_i, M_ii and c2_i: (1, u, u^2).
      const double u = CalibratedInput(c, held[h].accel)(i);
      Eigen::Vector3d grad(1, u, u * u);
      int idx[3] = {-1, -1, -1};
      const std::string ax(1, "xyz"[i]);
      for (std::size_t p = 0; p < c.parameter_names.size(); ++p) {
        if (c.parameter_names[p] == "bias_" + ax) idx[0] = static_cast<int>(p);
        if (c.parameter_names[p] == "M_" + ax + ax) idx[1] = static_cast<int>(p);
        if (c.parameter_names[p] == "c2_" + ax) idx[2] = static_cast<int>(p);
      }
      ASSERT_TRUE(idx[0] >= 0 && idx[1] >= 0 && idx[2] >= 0) << "parameter names";
      double var = held[h].accel_sem(i) * held[h].accel_sem(i);
      for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) var += grad(a) * c.covariance(idx[a], idx[b]) * grad(b);
      const double sd = std::sqrt(var) / std::abs(c.scale_factor(i));
      const double z = std::abs(norm - g) / sd;
      std::printf("seed %d held-out rest %s (%s up): |f| - g = %.2e m/s^2, sd %.2e (%.2f sigma)\n", static_cast<int>(seed),
                  held[h].label.c_str(), ax.c_str(), norm - g, sd, z);
      ++n;
      worst = std::max(worst, z);
      if (z > 3) ++outside3;
      EXPECT_LT(z, test::SigmaBound(15)) << "seed " << seed << " rest " << held[h].label;
    }
  }
  std::printf("%d held-out rests, %d outside 3 sigma, worst %.2f sigma\n", n, outside3, worst);
  EXPECT_EQ(n, 15);
}

// The simulated Ferraris MEMS accelerometer chi2 (31 to 158 for 12 dof over
// seeds 1-5 without a prior, 3 to 12 with the datasheet's) comes from the
// rests' sigma: 8 s show their white noise, not the 300 ug bias wander between
// rests. Without the noise specification the result says so and what to give.
TEST(FerrarisCalibration, AnAccelerometerChi2AboveItsDofWithoutANoiseSpecificationAsksForThePrior) {
  const Sim s = SimulateProcedure("ferraris", "mems", 1);
  auto says = [](const CalibrationResult& r) {
    for (const auto& w : r.warnings)
      if (w.find("no --prior gives the accelerometers' bias_instability") != std::string::npos) return true;
    return false;
  };
  const CalibrationResult bare = Calibrate(s.rec, ByProcedure());
  ASSERT_TRUE(bare.accel);
  EXPECT_TRUE(bare.accel->model_rejected) << bare.accel->chi2;
  EXPECT_TRUE(says(bare));
  const ImuPreset preset = MakeImuPreset("mems", 1);
  const CalibrationResult with = Calibrate(s.rec, ByProcedure(), Prior{preset.nominal.gyro, preset.nominal.accel, "datasheet"});
  ASSERT_TRUE(with.accel);
  EXPECT_FALSE(with.accel->model_rejected) << with.accel->chi2;
  EXPECT_FALSE(says(with));
}

// A ferraris recording changed by `edit`, calibrated with the datasheet prior
// (so the gyro scale, and with it each turn's angle, is known): the message of
// the Error it must raise.
std::string FerrarisError(const std::function<void(Procedure*)>& edit) {
  Procedure p = ProcedurePreset("ferraris", 45);
  edit(&p);
  Recording rec;
  SimulationOptions o;
  o.seed = 7;
  o.rate_hz = 100;
  SimulationTruth truth;
  const ImuPreset imu = MakeImuPreset("mems", 7);
  Simulate(imu, p, Site::At(45, 100), o,
           [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double) {
             rec.t.push_back(t);
             rec.gyro.push_back(g);
             rec.accel.push_back(a);
           },
           &truth);
  const Prior prior{imu.nominal.gyro, imu.nominal.accel, "mems datasheet"};
  try {
    Calibrate(rec, ByProcedure(RecordedProcedure::kFerraris), prior);
  } catch (const Error& e) {
    return e.what();
  }
  return "no error";
}

TEST(ProcedureRecognition, TrimsTheEndOfATurnFromARestInRadiansPerSecondAsInCounts) {
  // A rest of 400 samples whose last 40 hold the end of a turn (0.05 rad/s): the trim must cut
  // them whatever the unit, here rad/s as the reader gives it for a recording in deg/s.
  test::Normal g(11);
  Recording rec;
  for (std::size_t i = 0; i < 400; ++i) {
    rec.t.push_back(0.01 * static_cast<double>(i));
    const double turn = i >= 360 ? 0.05 : 0.0;
    rec.gyro.push_back(Eigen::Vector3d(1e-4 * g(), 1e-4 * g(), turn + 1e-4 * g()));
    rec.accel.push_back(Eigen::Vector3d(0, 0, 9.8));
  }
  StaticInterval iv;
  iv.i0 = 0;
  iv.i1 = 400;
  const std::vector<StaticInterval> out = TrimToGyroRest(rec, {iv});
  ASSERT_EQ(out.size(), 1u);
  EXPECT_LE(out[0].i0, 5u);  // the moving mean of 11 samples starts at its half-width
  EXPECT_LE(out[0].i1, 360u);
  EXPECT_GE(out[0].i1, 350u);
}

TEST(FerrarisCalibration, RefusesFiveFacesNamingTheMissingOne) {
  const std::string m = FerrarisError([](Procedure* p) { p->steps.pop_back(); });  // no -y up
  EXPECT_NE(m.find("missing: -y up"), std::string::npos) << m;
}

TEST(FerrarisCalibration, RefusesATurnOf270DegreesNamingItsAngle) {
  const std::string m = FerrarisError([](Procedure* p) {
    for (auto& st : p->steps)
      if (st.turn && st.turn->axis.x() == 1) st.turn->angle_rad = 1.5 * units::kPi;
  });
  // 270 deg through the datasheet scale factor (the unit's own differs by a percent or so).
  EXPECT_NE(m.find("the turn about x integrates to 2"), std::string::npos) << m;
  EXPECT_NE(m.find("deg, not a whole number of turns"), std::string::npos) << m;
}

TEST(FerrarisCalibration, RefusesATurnAboutTwoAxesAtOnce) {
  const std::string m = FerrarisError([](Procedure* p) {
    for (auto& st : p->steps)
      if (st.turn && st.turn->axis.z() == 1) st.turn->axis = Eigen::Vector3d(1, 0, 1).normalized();
  });
  EXPECT_NE(m.find("a turn about two axes at once"), std::string::npos) << m;
}

TEST(ApplyCli, PassesTheOtherTriadThroughAResultOfOneAndSaysSo) {
  using test::CliResult;
  using test::RunCli;
  using test::TempDir;
  const std::string d = TempDir("apply_one_triad");
  ASSERT_EQ(RunCli(fmt::format("simulate -p ferraris -i mems --rate 100 -q -o {}/s", d)).exit_code, 0);
  const CliResult c = RunCli(fmt::format(
      "calibrate {0}/s/imu.csv --procedure ferraris --sensor accel --latitude 45 -q -o {0}/acc.json", d));
  ASSERT_EQ(c.exit_code, 0) << c.err;
  const CliResult a = RunCli(fmt::format("apply --calibration {0}/acc.json {0}/s/imu.csv -q -o {0}/out.csv", d));
  ASSERT_EQ(a.exit_code, 0) << a.err;
  EXPECT_NE(a.err.find("holds no gyro calibration: the gyro columns pass through as read"), std::string::npos) << a.err;
  std::ifstream in(d + "/out.csv");
  std::string header, first;
  std::getline(in, header);
  std::getline(in, first);
  EXPECT_EQ(header, "t,gx_raw,gy_raw,gz_raw,ax,ay,az");
  std::ifstream raw(d + "/s/imu.csv");
  std::string rh, r1;
  std::getline(raw, rh);
  std::getline(raw, r1);
  // The gyro counts are the recording's own (integers as read).
  EXPECT_EQ(first.substr(first.find(',') + 1, 10).substr(0, 3), r1.substr(r1.find(',') + 1, 3));
}

// Ferraris faces of a FOG (no g-sensitivity): the vertical Earth rate alone
// differs between the faces far more than a FOG's noise, as a diagonal G would.
// Judged with it removed at the known latitude (docs/theory.md §9.6), G is
// left out on every seed; on a consumer IMU (0.1 (deg/s)/g) it is still used.
TEST(FerrarisCalibration, LeavesOutTheGSensitivityOfAFogAndKeepsAConsumerImus) {
  for (std::uint64_t seed : {1, 2, 3}) {
    for (const char* imu : {"paper-fog", "consumer"}) {
      const Sim s = SimulateProcedure("ferraris", imu, seed);
      const ImuPreset preset = MakeImuPreset(imu, seed);
      const Prior prior{preset.nominal.gyro, preset.nominal.accel, "datasheet"};
      const CalibrationResult r = Calibrate(s.rec, ByProcedure(RecordedProcedure::kFerraris), prior);
      ASSERT_EQ(r.status, CalibrationStatus::kConverged) << imu << " seed " << seed << ": " << r.message;
      ASSERT_TRUE(r.gyro);
      const bool fog = std::string(imu) == "paper-fog";
      EXPECT_EQ(r.gyro->g_sensitivity.has_value(), !fog)
          << imu << " seed " << seed << ": " << (r.procedure ? r.procedure->gyro_method : "");
    }
  }
}

}  // namespace
}  // namespace strapcal
