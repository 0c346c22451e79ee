// Guided field sessions (field_session.hpp): sources through a pseudo-terminal, captures driven by
// the samples, calibration against truth, errors that keep the samples, resume from the folder.
#include "strapcal/field_session.hpp"

#include <gtest/gtest.h>
#include <poll.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <thread>

#include "strapcal/atomic_file.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/error.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {
using nlohmann::json;
namespace fs = std::filesystem;

FieldSetup SimSetup(const ImuPreset& imu, double dwell_s) {
  FieldSetup s;
  s.procedure = ProcedurePreset("best6", 43.88);
  s.site = Site::At(43.88, 220);
  s.prior = imu.nominal;
  s.truth = imu.truth;
  s.reader = ImuCsvReaderOptions();
  s.rate_hz = 200;
  s.simulated = true;
  s.source_name = "simulator";
  s.options.min_dwell_s = dwell_s;
  s.calibrate.trim_s = 0;
  return s;
}

bool WaitFor(const std::function<bool()>& done, double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!done()) {
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

std::size_t LinesOf(const std::string& file) {
  std::ifstream in(file);
  std::size_t n = 0;
  for (std::string l; std::getline(in, l);) ++n;
  return n;
}

// Good imu.csv lines of a unit at rest in ENU (counts), times from t0.
std::string RestLines(const ImuPreset& imu, double t0, int n) {
  const Site site = Site::At(43.88, 220);
  const Eigen::Vector3d a = imu.truth.accel.Output(site.SpecificForceEnu(), Eigen::Vector3d::Zero());
  const Eigen::Vector3d g = imu.truth.gyro.Output(site.EarthRateEnu(), site.SpecificForceEnu());
  std::string s;
  for (int i = 0; i < n; ++i)
    s += fmt::format("{:.6f},{},{},{},{},{},{}\n", t0 + i * 0.005, g(0), g(1), g(2), a(0), a(1), a(2));
  return s;
}

TEST(FieldSession, WalksABest6SessionFromASimulatorOnAPseudoTerminalWithinTheSigmaBoundOfTruth) {
  const std::string dir = test::TempDir("field_walk");
  const ImuPreset imu = MakeImuPreset("nav-fog", 21);
  FieldSetup setup = SimSetup(imu, 30);
  FieldSession session(dir, setup);
  PseudoTerminal pty = OpenPseudoTerminal();
  const int fd = OpenSerialPort(pty.slave_name, 115200);  // the path of a real serial port
  LiveSimulatorOptions so;
  so.seed = 21;
  so.speed = 100;
  so.truth_path = dir + "/truth.json";  // as serve --simulate: with the drift of this unit
  LiveSimulator sim(imu, StaticAttitudes(setup.procedure), setup.site, so, pty.master);
  LineReader reader(fd, &session, pty.slave_name);
  for (int k = 0; k < 6; ++k) {
    sim.Place(k);
    session.NoteSimPlaced(k);
    ASSERT_TRUE(WaitFor([&] { return session.current() == k + 1; }, 60)) << session.StatusJson();
  }
  sim.Stop();
  reader.Stop();
  const json st = json::parse(session.StatusJson());
  EXPECT_EQ(st["bad_lines"], 0);
  EXPECT_TRUE(st["errors"].empty()) << st["errors"].dump();
  // Every sample is in the recording.
  EXPECT_EQ(LinesOf(dir + "/imu.csv"), session.samples() + 1);
  const json cal = json::parse(session.CalibrateJson());
  ASSERT_EQ(cal["status"], "converged") << cal["message"];
  EXPECT_TRUE(fs::exists(dir + "/report.html"));
  const CalibrationResult r = LoadCalibration(dir + "/calibration.json");
  const Comparison c = Compare({r}, {"field"}, LoadTruthForComparison(dir + "/truth.json"));
  int checked = 0;
  for (const ComparisonChannel& ch : c.channels)
    for (const ComparisonEntry& e : ch.entries) {
      // One session (the claim is the walk): its 12 truth checks get the bound for 12.
      EXPECT_LT(std::abs(e.scale_factor_error_sigma), test::SigmaBound(12)) << ch.axis;
      EXPECT_LT(std::abs(e.bias_error_sigma), test::SigmaBound(12)) << ch.axis;
      checked += 2;
    }
  EXPECT_EQ(checked, 12);
  // The geometry of the six positions: every parameter seen.
  const json g = json::parse(session.GeometryJson());
  for (const char* t : {"accel", "gyro"}) {
    ASSERT_TRUE(g[t].contains("dilution")) << g.dump();
    for (double d : g[t]["dilution"]) EXPECT_GT(d, 0) << t;
  }
  ::close(fd);
  ::close(pty.master);
  ::close(pty.slave);
}

TEST(FieldSession, AGarbageLineIsShownAsAnErrorAndTheSamplesAreKept) {
  const std::string dir = test::TempDir("field_garbage");
  const ImuPreset imu = MakeImuPreset("nav-fog", 3);
  FieldSession session(dir, SimSetup(imu, 30));
  session.FeedText("t,gx,gy,gz,ax,ay,az\n" + RestLines(imu, 0, 100), 1);
  session.FeedText("1.0,12,zz,4,5,6,7\n\x01\x02\xff garbage\n", 2);
  session.FeedText(RestLines(imu, 1.5, 100), 3);
  EXPECT_EQ(session.samples(), 200u);
  EXPECT_EQ(session.bad_lines(), 2u);
  const json st = json::parse(session.StatusJson());
  ASSERT_EQ(st["errors"].size(), 2u);
  EXPECT_NE(st["errors"][0].get<std::string>().find("stream line 101"), std::string::npos) << st["errors"][0];
  EXPECT_NE(st["errors"][0].get<std::string>().find("gy"), std::string::npos) << st["errors"][0];
  EXPECT_EQ(LinesOf(dir + "/imu.csv"), 201u);
  EXPECT_EQ(LinesOf(dir + "/raw.txt"), 203u);  // every raw line, the garbage too
}

TEST(FieldSession, ADeviceThatDisappearsAndAStreamThatStopsAreShownAsErrorsAndTheSamplesAreKept) {
  const std::string dir = test::TempDir("field_gone");
  const ImuPreset imu = MakeImuPreset("nav-fog", 3);
  FieldSetup setup = SimSetup(imu, 30);
  setup.options.stream_timeout_s = 0.3;
  FieldSession session(dir, setup);
  PseudoTerminal pty = OpenPseudoTerminal();
  const int fd = OpenSerialPort(pty.slave_name, 9600);
  ::close(pty.slave);
  LineReader reader(fd, &session, pty.slave_name);
  const std::string text = "t,gx,gy,gz,ax,ay,az\n" + RestLines(imu, 0, 50);
  ASSERT_EQ(::write(pty.master, text.data(), text.size()), static_cast<ssize_t>(text.size()));
  ASSERT_TRUE(WaitFor([&] { return session.samples() == 50; }, 10));
  ASSERT_TRUE(WaitFor([&] { return json::parse(session.StatusJson())["stalled"].get<bool>(); }, 10));
  json st = json::parse(session.StatusJson());
  EXPECT_NE(st["errors"].back().get<std::string>().find("the stream stopped"), std::string::npos) << st.dump();
  ::close(pty.master);  // unplugged
  ASSERT_TRUE(WaitFor([&] { return !reader.running(); }, 10));
  st = json::parse(session.StatusJson());
  EXPECT_TRUE(st["source_failed"].get<bool>());
  EXPECT_NE(st["errors"].back().get<std::string>().find("disappeared"), std::string::npos) << st.dump();
  EXPECT_NE(st["errors"].back().get<std::string>().find("50 samples recorded so far are kept"), std::string::npos);
  EXPECT_EQ(LinesOf(dir + "/imu.csv"), 51u);
  ::close(fd);
}

TEST(FieldSession, ResumesFromItsFolderAndContinuesTheRecordingsTime) {
  const std::string dir = test::TempDir("field_resume");
  const ImuPreset imu = MakeImuPreset("nav-fog", 3);
  {
    FieldSession s(dir, SimSetup(imu, 1.5));
    s.FeedText("t,gx,gy,gz,ax,ay,az\n" + RestLines(imu, 0, 600), 1);  // 3 s at rest in ENU: position 1 done
    EXPECT_EQ(s.current(), 1);
    s.FeedText("3.0,1,2", 2);  // a partial line, as at a crash
  }
  {
    std::ofstream(dir + "/imu.csv", std::ios::app) << "3.005,1,2";  // a partial line written at a crash
    FieldSession s(dir, SimSetup(imu, 1.5));
    EXPECT_EQ(s.current(), 1);
    EXPECT_EQ(s.samples(), 600u);
    s.FeedText("t,gx,gy,gz,ax,ay,az\n" + RestLines(imu, 0, 10), 3);  // the device restarted its clock
    EXPECT_EQ(s.samples(), 610u);
  }
  const Recording rec = ReadRecording({dir + "/imu.csv"}, ImuCsvReaderOptions());
  ASSERT_EQ(rec.size(), 610u);
  EXPECT_GT(rec.t[600], rec.t[599]);  // strictly increasing across the restart
  const json state = json::parse(ReadFile(dir + "/field_state.json"));
  EXPECT_TRUE(state["positions"][0]["done"].get<bool>());
  // Another procedure on the same folder is refused.
  FieldSetup other = SimSetup(imu, 1.5);
  other.procedure = ProcedurePreset("classic6", 43.88);
  EXPECT_THROW(FieldSession(dir, other), Error);
}

TEST(FieldSession, AReplayedRecordingArrivesWholeThroughAPseudoTerminal) {
  const std::string sim = test::TempDir("field_replay_src");
  const ImuPreset imu = MakeImuPreset("nav-fog", 4);
  SimulationOptions so;
  so.dwell_s = 5;
  SimulateToDirectory(imu, ProcedurePreset("best6", 43.88), Site::At(43.88, 220), so, sim);
  const Recording rec = ReadRecording({sim + "/imu.csv"}, ImuCsvReaderOptions());
  const std::string dir = test::TempDir("field_replay");
  FieldSetup setup = SimSetup(imu, 3);
  setup.reader = ReplayReaderOptions(ImuCsvReaderOptions());
  FieldSession session(dir, setup);
  PseudoTerminal pty = OpenPseudoTerminal();
  const int fd = OpenSerialPort(pty.slave_name, 115200);
  LineReader reader(fd, &session, pty.slave_name);
  Replayer replay({sim + "/imu.csv"}, ImuCsvReaderOptions(), 200, pty.master);
  ASSERT_TRUE(WaitFor([&] { return session.samples() == rec.size(); }, 60)) << session.samples() << " of " << rec.size();
  replay.Stop();
  reader.Stop();
  const Recording got = ReadRecording({dir + "/imu.csv"}, ImuCsvReaderOptions());
  ASSERT_EQ(got.size(), rec.size());
  for (std::size_t i = 0; i < rec.size(); i += 997) {
    EXPECT_NEAR(got.t[i], rec.t[i], 1e-6);
    EXPECT_EQ(got.accel[i], rec.accel[i]);
    EXPECT_EQ(got.gyro[i], rec.gyro[i]);
  }
  // The first positions are found in the replay as they would be live (5 s dwells, 3 s captures).
  EXPECT_GE(session.current(), 1) << session.StatusJson();
  ::close(fd);
  ::close(pty.master);
  ::close(pty.slave);
}

TEST(FieldSession, NamesTypedByAUserStayInsideTheWorkFolder) {
  const std::string dir = test::TempDir("field_names");
  EXPECT_EQ(SafePathIn(dir, "SN-0042_a.json"), (fs::weakly_canonical(dir) / "SN-0042_a.json").string());
  for (const char* bad : {"", "..", "../x", "a/b", "/etc/passwd", ".hidden", "a\\b", "x;rm -rf", "$(id)", "a b"})
    EXPECT_THROW(SafePathIn(dir, bad), UsageError) << bad;
  EXPECT_THROW(SafePathIn(dir, std::string(101, 'a')), UsageError);
}

TEST(FieldSession, TheDwellReachesTheAccuracyAskedFor) {
  const ImuPreset imu = MakeImuPreset("nav-fog", 1);  // 10 ug/sqrt(Hz), 0.002 deg/sqrt(h)
  FieldOptions o;
  o.min_dwell_s = 10;
  EXPECT_DOUBLE_EQ(RequiredDwell(o, imu.nominal), 10);
  o.accel_target_ug = 1;  // (10 ug/sqrt(Hz) / 1 ug)^2 = 100 s
  EXPECT_NEAR(RequiredDwell(o, imu.nominal), 100, 1e-6);
  o.gyro_target_dph = 0.0005;  // (0.002 deg/sqrt(h) = 0.12 deg/h/sqrt(Hz)) / 0.0005 deg/h -> 57600 s
  EXPECT_NEAR(RequiredDwell(o, imu.nominal), 57600, 1e-3);
  o.settle_s = 0;
  EXPECT_NE(o.Validate(), "");
}

}  // namespace
}  // namespace strapcal

namespace strapcal {
namespace {

TEST(LiveSimulator, WritesTheTurnOnBiasPlusTheMeanDriftAtThePlacedPositionsAsTheSessionBias) {
  const std::string dir = test::TempDir("live_drift");
  const ImuPreset imu = MakeImuPreset("mems", 6);  // drift large against its bias resolution
  const Procedure proc = ProcedurePreset("best6", 43.88);
  PseudoTerminal pty = OpenPseudoTerminal();
  const int fd = OpenSerialPort(pty.slave_name, 115200);
  std::atomic<bool> draining{true};
  std::thread drain([&] {  // the reader a real session would be
    char buf[65536];
    while (draining) {
      pollfd p{fd, POLLIN, 0};
      if (::poll(&p, 1, 20) > 0 && ::read(fd, buf, sizeof buf) <= 0) break;
    }
  });
  LiveSimulatorOptions so;
  so.seed = 3;
  so.speed = 200;
  so.truth_path = dir + "/truth.json";
  so.truth_procedure = proc.name;
  LiveSimulator sim(imu, StaticAttitudes(proc), Site::At(43.88, 220), so, pty.master);
  // Written at once, with the turn-on bias: nothing placed yet.
  ImuModel t = LoadTruthForComparison(so.truth_path);
  EXPECT_EQ(t.gyro.bias, imu.truth.gyro.bias);
  ASSERT_TRUE(WaitFor([&] { return sim.lines_written() > 2000; }, 60));
  EXPECT_EQ(sim.mean_drift().samples, 0u);  // the unpacked rest is no position
  for (int k = 0; k < 3; ++k) {
    const std::size_t n0 = sim.lines_written();
    sim.Place(k);
    ASSERT_TRUE(WaitFor([&] { return sim.lines_written() > n0 + 6000; }, 60));
  }
  // Rewritten as the session goes: within a few wall seconds it holds drift.
  ASSERT_TRUE(WaitFor([&] { return LoadTruthForComparison(so.truth_path).accel.bias != imu.truth.accel.bias; }, 10));
  sim.Stop();
  const LiveDrift d = sim.mean_drift();
  EXPECT_GT(d.samples, 3u * 3000u);
  EXPECT_LT(d.samples + 2000u + 3u * 800u, sim.lines_written());  // not the unpacked rest, not the moves (>= 4 s)
  t = LoadTruthForComparison(so.truth_path);  // as at the stop
  for (int i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(t.gyro.bias(i), imu.truth.gyro.bias(i) + d.gyro(i)) << i;
    EXPECT_DOUBLE_EQ(t.accel.bias(i), imu.truth.accel.bias(i) + d.accel(i)) << i;
    EXPECT_NE(d.accel(i), 0) << i;
  }
  EXPECT_EQ(sim.TruthJson(), ReadFile(so.truth_path));
  {  // A simulator resumed on the file (a restarted server) continues the mean; another seed does not.
    LiveSimulatorOptions ro = so;
    ro.speed = 1;  // its first placed sample comes after the 0.5 s and the slew (>= 4 s)
    LiveSimulator resumed(imu, StaticAttitudes(proc), Site::At(43.88, 220), ro, pty.master, 3);
    const LiveDrift r = resumed.mean_drift();
    EXPECT_EQ(r.samples, d.samples);
    EXPECT_NEAR((r.accel - d.accel).norm(), 0, 1e-9 * d.accel.norm());
    resumed.Stop();
  }
  {
    LiveSimulatorOptions ro = so;
    ro.seed = 4;
    ro.truth_path = dir + "/truth-copy.json";
    fs::copy_file(so.truth_path, ro.truth_path);
    LiveSimulator other(imu, StaticAttitudes(proc), Site::At(43.88, 220), ro, pty.master, 3);
    EXPECT_EQ(other.mean_drift().samples, 0u);
    other.Stop();
  }
  draining = false;
  drain.join();
  ::close(fd);
  ::close(pty.master);
  ::close(pty.slave);
}

}  // namespace
}  // namespace strapcal
