// Tests of sessions (session.hpp, docs/session.md): what a user may write by
// hand, what it refuses and how, and the round trip simulate -> detect
// --write-session -> calibrate --session against calibrating the simulated
// session directly.
#include "strapcal/session.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

namespace fs = std::filesystem;

std::string ErrorOf(const std::string& text) {
  try {
    SessionFromJsonText(text, "s.json");
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(Session, AHandWrittenSessionNeedsOnlyItsWindows) {
  const Session s = SessionFromJsonText(R"({"positions": [{"start_s": 1, "end_s": 5}, {"start_sample": 800, "end_sample": 1200}],
      "rotations": [{"axis": [0, 0, 1], "frame": "body", "angle_deg": 90, "start_s": 5, "end_s": 8}]})",
                                        "s.json");
  EXPECT_FALSE(s.site.has_value());
  EXPECT_FALSE(s.nominal.has_value());
  ASSERT_EQ(s.positions.size(), 2u);
  EXPECT_EQ(s.positions[0].label, "p01");
  EXPECT_FALSE(s.positions[0].c_b_n.has_value());
  EXPECT_EQ(*s.positions[1].start_sample, 800u);
  ASSERT_EQ(s.rotations.size(), 1u);
  EXPECT_NEAR(*s.rotations[0].angle_rad, units::kPi / 2, 1e-15);
  EXPECT_EQ(s.recording, std::vector<std::string>{"imu.csv"});
  // Sample windows take their times from the recording: [t[800], t[1200]).
  Recording rec;
  for (int i = 0; i < 2000; ++i) {
    rec.t.push_back(0.01 * i);
    rec.gyro.emplace_back(0, 0, 0);
    rec.accel.emplace_back(0, 0, 0);
  }
  Session r = s;
  ResolveWindows(&r, rec);
  EXPECT_DOUBLE_EQ(r.positions[1].start_s, rec.t[800]);
  EXPECT_DOUBLE_EQ(r.positions[1].end_s, rec.t[1200]);
  Session beyond = s;
  beyond.positions[1].end_sample = 2001;
  EXPECT_THROW(ResolveWindows(&beyond, rec), Error);
}

TEST(Session, RefusesWhatItCannotUseNamingTheField) {
  EXPECT_EQ(ErrorOf(R"({"positions": [{"start_s": 1}]})"), "s.json: positions[0]: missing \"end_s\"");
  EXPECT_EQ(ErrorOf(R"({"positions": [{"label": "a"}]})"),
            "s.json: positions[0]: missing the window: \"start_s\" and \"end_s\" (s), or \"start_sample\" and "
            "\"end_sample\" (sample indices)");
  EXPECT_EQ(ErrorOf(R"({"positions": [{"start_s": 1, "end_s": 2, "start_sample": 3, "end_sample": 4}]})"),
            "s.json: positions[0]: give the window in seconds (start_s, end_s) or in samples (start_sample, "
            "end_sample), not both");
  EXPECT_EQ(ErrorOf(R"({"positions": [{"start_sample": -3, "end_sample": 4}]})"),
            "s.json: positions[0].start_sample: expected a sample index (an integer >= 0), got -3");
  EXPECT_EQ(ErrorOf(R"({"rotations": [{"axis": [0, 0, 1], "start_s": 1, "end_s": 2}]})"),
            "s.json: rotations[0]: a rotation needs its rate (\"rate_radps\", rad/s) or its angle (\"angle_deg\", deg)");
  EXPECT_EQ(ErrorOf(R"({"units": {"gyro": "furlongs"}})"),
            "s.json: units.gyro: unknown unit \"furlongs\"; expected counts, rad/s, deg/s, deg/h (gyros) or m/s^2, g, "
            "mg, ug (accelerometers)");
  EXPECT_EQ(ErrorOf(R"({"units": {"accel": "deg/s"}})"),
            "s.json: units.accel: \"deg/s\" is not an accelerometer unit; expected counts, m/s^2, g, mg or ug");
  EXPECT_EQ(ErrorOf(R"({"site": {"latitude_deg": 91, "height_m": 0}})").rfind("s.json: site: ", 0), 0u);
  EXPECT_EQ(ErrorOf("[]"), "s.json: expected a JSON object (a strapcal session, docs/session.md)");
}

// The acceptance round trip of issue 11: a session written by detect from the
// recording alone calibrates like the simulated session itself (the detected
// windows differ slightly from the commanded ones: within 0.25 sigma).
TEST(SessionCli, DetectWriteSessionThenCalibrateSessionMatchesTheSimulatedSession) {
  const std::string d = test::TempDir("session_roundtrip");
  ASSERT_EQ(test::RunCli("simulate -p paper24 -i paper-fog --dwell 60 --rate 50 -q --out " + d + "/s").exit_code, 0);
  // The factory values the simulated session carries, as a prior file for detect.
  const auto sj = nlohmann::json::parse(ReadFile(d + "/s/session.json"));
  WriteFileAtomic(d + "/prior.json", sj["nominal"].dump(1));
  auto r = test::RunCli("calibrate " + d + "/s -m norm-lm -q --out " + d + "/direct.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  r = test::RunCli("detect " + d + "/s/imu.csv --prior " + d + "/prior.json -q --write-session " + d + "/t.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const Session t = LoadSession(d + "/t.json");
  ASSERT_EQ(t.positions.size(), 24u);
  EXPECT_EQ(t.recording, std::vector<std::string>{"s/imu.csv"});
  EXPECT_EQ(t.rotations.size(), 23u);
  // The paper's 24: two of every eight positions have an axis along gravity.
  int suggested = 0;
  for (const auto& p : t.positions) suggested += !p.suggested_orientation.empty();
  EXPECT_EQ(suggested, 3 * 4);
  // The detected windows lie already 1.25 s inside the rests (half the variance window, 1 s at 50 Hz, and
  // the detector's 0.25 s edge trim): 0.75 s more trim gives the 2 s of the direct run.
  r = test::RunCli("calibrate " + d + "/s/imu.csv --session " + d + "/t.json --latitude 43.88 --height 220 -m norm-lm "
                   "--trim 0.75 -q --out " + d + "/via.json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const CalibrationResult a = LoadCalibration(d + "/direct.json"), b = LoadCalibration(d + "/via.json");
  for (const auto& [x, y] : {std::pair{a.accel, b.accel}, std::pair{a.gyro, b.gyro}})
    for (int i = 0; i < 3; ++i) {
      const std::string what = fmt::format("{} axis {}", ToString(x->sensor), i);
      EXPECT_LT(std::abs(x->scale_factor(i) - y->scale_factor(i)), 0.25 * x->scale_factor_sd(i)) << what;
      EXPECT_LT(std::abs(x->bias(i) - y->bias(i)), 0.25 * x->bias_sd(i)) << what;
      std::printf("round trip %s: dK/sd %.3f, dB/sd %.3f\n", what.c_str(),
                  (x->scale_factor(i) - y->scale_factor(i)) / x->scale_factor_sd(i), (x->bias(i) - y->bias(i)) / x->bias_sd(i));
    }
  // The rotations integrated from the gyros: the paper's 45 deg steps about North (and the turns between the starts).
  int steps45 = 0;
  for (const auto& rot : t.rotations) steps45 += std::abs(units::RadToDeg(*rot.angle_rad) - 45) < 1;
  EXPECT_EQ(steps45, 3 * 7);
}

TEST(SessionCli, CalibrateSessionRefusesAWindowBeyondTheRecording) {
  const std::string d = test::TempDir("session_beyond");
  ASSERT_EQ(test::RunCli("simulate -p best6 --dwell 20 --rate 20 -q --out " + d + "/s").exit_code, 0);
  WriteFileAtomic(d + "/u.json", R"({"site": {"latitude_deg": 43.88, "height_m": 220},
      "positions": [{"label": "late", "start_sample": 99990, "end_sample": 100500}]})");
  const auto r = test::RunCli("calibrate " + d + "/s/imu.csv --session " + d + "/u.json -m norm-lm -q --out " + d + "/r.json");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.err.rfind("strapcal calibrate: \"late\": window of samples 99990 to 100500 ends beyond the recording's ", 0),
            0u) << r.err;
  EXPECT_FALSE(fs::exists(d + "/r.json"));
}

}  // namespace strapcal
