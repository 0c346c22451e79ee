// Tests of static detection (static_detector.hpp) and `strapcal detect`.
#include "strapcal/static_detector.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <fstream>
#include <functional>
#include <sstream>
#include <nlohmann/json.hpp>
#include <sys/resource.h>

#include "strapcal/error.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/rng.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

const std::string kXsensAcc = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_acc.mat";
const std::string kXsensGyro = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_gyro.mat";

// A synthetic recording at 100 Hz (counts): rest of `init` s, then `poses`
// rests of `dwell` s joined by 3 s of shaking; accel noise 3 counts.
Recording Synthetic(int poses, double init, double dwell, std::vector<std::pair<double, double>>* truth) {
  Recording r;
  Rng rng(7);
  auto n = [](Rng& g) { return 3 * g.Gaussian(); };
  double t = 0;
  auto add = [&](double dur, const Eigen::Vector3d& f, bool moving) {
    const double t0 = t;
    while (t < t0 + dur) {
      Eigen::Vector3d a = 32768 * Eigen::Vector3d::Ones() + 400 * f + Eigen::Vector3d(n(rng), n(rng), n(rng));
      if (moving) a += 300 * Eigen::Vector3d(std::sin(7 * t), std::cos(5 * t), std::sin(3 * t));
      r.t.push_back(t);
      r.accel.push_back(a);
      r.gyro.push_back(Eigen::Vector3d::Constant(32768));
      t += 0.01;
    }
    if (!moving && truth) truth->push_back({t0, t});
  };
  add(init, Eigen::Vector3d(0, 0, 9.8), false);
  for (int p = 0; p < poses; ++p) {
    add(3, Eigen::Vector3d::Zero(), true);
    const double az = 0.7 * p, el = std::sin(1.3 * p);
    add(dwell, 9.8 * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)), false);
  }
  add(3, Eigen::Vector3d::Zero(), true);
  return r;
}

TEST(StaticDetector, FindsEveryRestOfASyntheticRecordingWithinTheWindow) {
  std::vector<std::pair<double, double>> truth;
  const Recording r = Synthetic(20, 30, 5, &truth);
  const StaticDetection d = DetectStatic(r, {});
  ASSERT_EQ(d.intervals.size(), truth.size());
  for (std::size_t k = 0; k < truth.size(); ++k) {
    // Inside the true rest, and missing at most half a window + trim + 0.2 s at each end.
    EXPECT_GE(d.intervals[k].mean.start_s, truth[k].first - 1e-9);
    EXPECT_LE(d.intervals[k].mean.end_s, truth[k].second + 1e-9);
    EXPECT_LT(d.intervals[k].mean.start_s - truth[k].first, 0.5 + 0.25 + 0.2);
    EXPECT_LT(truth[k].second - d.intervals[k].mean.end_s, 0.5 + 0.25 + 0.2);
  }
  EXPECT_EQ(d.candidates.size(), 9u);
  EXPECT_TRUE(std::isfinite(d.accel_fit.chi2));
}

std::string DetectionError(const Recording& r, const StaticDetectorOptions& o = {}) {
  try {
    DetectStatic(r, o);
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(StaticDetector, RefusesTooFewIntervalsWithTheCountsFound) {
  const std::string m = DetectionError(Synthetic(1, 30, 5, nullptr));
  EXPECT_EQ(m.substr(0, m.find('\n')),
            "static detection failed: found at most 2 static intervals, fewer than the 12 needed (--min-intervals): "
            "record more poses with rests of a few seconds (every axis up and down), or check that the rests are as "
            "quiet as the initial 30 s; per threshold k (times the initial variance):");
  // One line per run of thresholds that gave the same: here every k found the 2 rests.
  EXPECT_NE(m.find("\n  k = 2 to 10: 2 intervals, fewer than 12 (--min-intervals)"), std::string::npos) << m;
  EXPECT_EQ(std::count(m.begin(), m.end(), '\n'), 1) << m;
}

// Regression (issue 11): 13 rests found, yet the advice said "record at least 12 poses".
TEST(StaticDetector, ThirteenRestsInOneAttitudeGetAdviceAboutTheAttitudesNotTheirNumber) {
  Recording r;
  Rng rng(3);
  double t = 0;
  for (int p = 0; p < 14; ++p)
    for (double t0 = t; t < t0 + (p == 0 ? 30 : 5) + 3; t += 0.01) {
      const bool moving = t > t0 + (p == 0 ? 30 : 5);
      Eigen::Vector3d a = 32768 * Eigen::Vector3d::Ones() + Eigen::Vector3d(0, 0, 3920) +
                          3 * test::GaussianVector(rng);
      if (moving) a += 300 * Eigen::Vector3d(std::sin(7 * t), std::cos(5 * t), std::sin(3 * t));
      r.t.push_back(t);
      r.accel.push_back(a);
      r.gyro.push_back(Eigen::Vector3d::Constant(32768));
    }
  const std::string m = DetectionError(r);
  EXPECT_EQ(m.rfind("static detection failed: the intervals found do not support the m9 norm fit that chooses the "
                    "threshold: accel ellipsoid start: axis x does not change between positions (spread ", 0), 0u) << m;
  EXPECT_NE(m.find("the poses must point every axis up and down; per threshold k"), std::string::npos) << m;
  EXPECT_EQ(m.find("record more poses"), std::string::npos) << m;
  EXPECT_LE(std::count(m.begin(), m.end(), '\n'), 9) << m;
}

TEST(StaticDetector, NamesAMovingInitialRestAndTheInitThatFits) {
  // The first pose's rest lasts 12 s, shorter than --init 30: the motion after it is inside the initial period.
  const Recording r = Synthetic(20, 12, 5, nullptr);
  EXPECT_EQ(DetectionError(r),
            "the initial rest period (the first 30 s, option --init) is not at rest: the accelerometers move by 12 s "
            "(moving variance 1.08e+04 times the median of that period); give --init 10 (the still part), or record "
            "a longer rest at the start");
  StaticDetectorOptions o;
  o.init_s = 10;
  EXPECT_GE(DetectStatic(r, o).intervals.size(), 20u);
}

TEST(StaticDetector, RefusesARecordingShorterThanTheInitialRest) {
  const Recording r = Synthetic(0, 10, 5, nullptr);
  EXPECT_THROW(DetectStatic(r, {}), Error);
}

// A window far longer than the recording (the option is bounded only by the
// recording, which a stream does not know in advance) is refused as too long
// for the recording, without reserving the window: run in a child whose
// address space is 3 GiB, as the adversary's (scripts/adversary.py); the ring
// of 10^9 + 1 samples was 24 GB and died of bad_alloc there.
TEST(StaticDetector, AWindowLongerThanTheRecordingIsRefusedWithoutReservingIt) {
  if (std::getenv("STRAPCAL_SANITIZED")) GTEST_SKIP() << "the sanitizers' shadow memory needs more address space";
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const Recording r = Synthetic(6, 10, 5, nullptr);
  StaticDetectorOptions o;
  o.init_s = 10;
  o.window_samples = 1000000001;
  auto child = [&] {
    const rlimit limit{rlim_t{3} << 30, rlim_t{3} << 30};
    setrlimit(RLIMIT_AS, &limit);
    int code = 4;
    try {
      DetectStatic(r, o);
    } catch (const Error& e) {
      code = std::string(e.what()).find("recording too short") != std::string::npos ? 0 : 2;
    } catch (const std::bad_alloc&) {
      code = 3;
    }
    std::_Exit(code);
  };
  EXPECT_EXIT(child(), ::testing::ExitedWithCode(0), "");
}

TEST(StaticDetector, MovingVarianceMatchesDirectComputation) {
  const Recording r = Synthetic(3, 30, 5, nullptr);
  const std::vector<double> s = MovingVarianceNorm(r.accel, 11);
  for (std::size_t i : {5ul, 100ul, 3005ul, 4100ul, r.size() - 6}) {
    Eigen::Vector3d m = Eigen::Vector3d::Zero(), v = Eigen::Vector3d::Zero();
    for (std::size_t k = i - 5; k <= i + 5; ++k) m += r.accel[k];
    m /= 11;
    for (std::size_t k = i - 5; k <= i + 5; ++k) v += (r.accel[k] - m).cwiseAbs2();
    EXPECT_NEAR(s[i], (v / 10).norm(), 1e-6 * (v / 10).norm()) << i;
  }
  EXPECT_TRUE(std::isinf(s[4]));
}

TEST(StaticDetector, FindsAtLeast38IntervalsInTheXsensRecording) {
  const Recording rec = ReadRecording({kXsensAcc, kXsensGyro}, {});
  StaticDetectorOptions o;
  o.init_s = 50;  // imu_tk's example setting; the recording starts with ~51 s of rest
  const StaticDetection d = DetectStatic(rec, o);
  std::printf("xsens: %s\n", d.BriefReport().c_str());
  for (const auto& c : d.candidates)
    std::printf("  k=%g intervals=%zu chi2/dof=%.4g %s\n", c.multiplier, c.intervals, c.chi2_per_dof, c.note.c_str());
  EXPECT_GE(d.intervals.size(), 38u);
  EXPECT_LE(d.intervals.size(), 42u);
  for (const auto& iv : d.intervals) EXPECT_GE(iv.duration_s(), 1.0);
}

TEST(SessionTemplate, GivesOnePositionPerRestWithItsUpAxisAndOneRotationPerMotion) {
  std::vector<std::pair<double, double>> truth;
  Recording r = Synthetic(14, 30, 5, &truth);
  for (auto& g : r.gyro) g.setZero();  // in rad/s: the synthetic recording does not turn
  const StaticDetection d = DetectStatic(r, {});
  SessionTemplateOptions o;
  o.gyro_unit = ValueUnit::kRadPerS;
  const Session s = SessionTemplate(r, d, o);
  ASSERT_EQ(s.positions.size(), d.intervals.size());
  EXPECT_EQ(s.rotations.size(), d.intervals.size() - 1);
  EXPECT_FALSE(s.site.has_value());
  // The initial rest: specific force along +z (positive scale factors assumed).
  EXPECT_EQ(s.positions[0].up_axis, "+z");
  EXPECT_EQ(s.positions[0].suggested_orientation, "ENU");
  EXPECT_FALSE(s.positions[0].c_b_n.has_value());  // a suggestion, never a commanded attitude
  EXPECT_NEAR(s.positions[0].specific_force_mps2->norm(), 9.80665, 0.05);  // the detection's own norm fit
  for (const auto& rot : s.rotations) EXPECT_NEAR(*rot.angle_rad, 0.0, 1e-12);
  // What it writes, it reads back.
  const Session b = SessionFromJsonText(ToJson(s), "t.json");
  EXPECT_EQ(b.positions.size(), s.positions.size());
  EXPECT_EQ(b.positions[3].start_s, s.positions[3].start_s);
  EXPECT_EQ(b.positions[0].suggested_orientation, "ENU");
}

TEST(DetectCli, WritesIntervalsJsonForTheXsensPair) {
  const std::string d = test::TempDir("detect_cli");
  const auto r = test::RunCli(fmt::format("detect {} {} --init 50 --out {}/iv.json", kXsensAcc, kXsensGyro, d));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::ifstream in(d + "/iv.json");
  const nlohmann::json j = nlohmann::json::parse(in);
  EXPECT_EQ(j["format"], "strapcal-intervals");
  ASSERT_GE(j["intervals"].size(), 38u);
  const auto& first = j["intervals"][0];
  for (const char* k : {"start_s", "end_s", "duration_s", "accel_mean", "accel_noise_sd", "gyro_mean", "gyro_noise_sd"})
    EXPECT_TRUE(first.contains(k)) << k;
  EXPECT_NEAR(first["accel_noise_sd"][0].get<double>(), 3.3, 0.5);  // README: ~3.3 counts in the initial rest
}

// --- Streaming (docs/detect.md#memory): a file read in passes gives what the recording in memory gives.

// Every field of two detections, bit for bit.
void ExpectSameDetection(const StaticDetection& a, const StaticDetection& b, const std::string& what) {
  EXPECT_EQ(a.init_variance, b.init_variance) << what;
  EXPECT_EQ(a.multiplier, b.multiplier) << what;
  EXPECT_EQ(a.threshold, b.threshold) << what;
  ASSERT_EQ(a.candidates.size(), b.candidates.size()) << what;
  for (std::size_t k = 0; k < a.candidates.size(); ++k) {
    EXPECT_EQ(a.candidates[k].intervals, b.candidates[k].intervals) << what << " k " << k;
    EXPECT_EQ(a.candidates[k].note, b.candidates[k].note) << what << " k " << k;
    if (!std::isnan(a.candidates[k].chi2_per_dof))
      EXPECT_EQ(a.candidates[k].chi2_per_dof, b.candidates[k].chi2_per_dof) << what << " k " << k;
  }
  // The JSON holds every interval's window, means, noise and SEM at full precision.
  EXPECT_EQ(ToJson(a, "r", ValueUnit::kCounts, ValueUnit::kCounts), ToJson(b, "r", ValueUnit::kCounts, ValueUnit::kCounts))
      << what;
}

// The intervals of one threshold by the rule of the file comment, on the whole
// moving-variance array: an oracle written apart from the streaming runs.
std::vector<std::pair<std::size_t, std::size_t>> RunsBelow(const Recording& rec, double threshold,
                                                           const StaticDetectorOptions& o) {
  const std::vector<double> s = MovingVarianceNorm(rec.accel, o.window_samples);
  std::vector<std::pair<std::size_t, std::size_t>> out;
  for (std::size_t i = 0; i < s.size();) {
    if (!(s[i] < threshold)) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j < s.size() && s[j] < threshold) ++j;
    const std::size_t a = rec.LowerIndex(rec.t[i] + o.trim_s);
    std::size_t b = j;
    while (b > a && rec.t[b - 1] > rec.t[j - 1] - o.trim_s) --b;
    if (b > a + 1 && rec.t[b - 1] - rec.t[a] >= o.min_duration_s) out.push_back({a, b});
    i = j;
  }
  return out;
}

struct StreamCase {
  std::string name, args;
  double init_s;
};

TEST(StaticDetectorStreaming, AFileReadInPassesGivesTheDetectionOfTheRecordingInMemory) {
  const std::vector<StreamCase> cases = {
      {"st_paper24_s1", "--procedure paper24 --imu nav-fog --rate 100 --dwell 20 --seed 1", 15},
      {"st_paper24_s2", "--procedure paper24 --imu tactical-fog --rate 100 --dwell 15 --seed 2", 0},
      {"st_tilted12", "--procedure tilted12 --imu nav-fog --rate 50 --dwell 40 --seed 3", 30},
      {"st_multipose", "--procedure multi-pose --imu nav-fog --rate 100 --seed 4", 9},
  };
  for (const StreamCase& c : cases) {
    const std::string dir = test::FreshSession(c.name, c.args);
    const std::vector<std::string> files = {dir + "/imu.csv"};
    const ReaderOptions ro = ImuCsvReaderOptions();
    const Recording rec = ReadRecording(files, ro);
    StaticDetectorOptions o;
    o.init_s = c.init_s;
    const StaticDetection mem = DetectStatic(rec, o);
    ASSERT_GE(mem.intervals.size(), 12u) << c.name;
    // Each interval: the rule on the whole array, and AverageWindow's means.
    const auto oracle = RunsBelow(rec, mem.threshold, o);
    ASSERT_EQ(oracle.size(), mem.intervals.size()) << c.name;
    for (std::size_t k = 0; k < oracle.size(); ++k) {
      EXPECT_EQ(mem.intervals[k].i0, oracle[k].first) << c.name << " " << k;
      EXPECT_EQ(mem.intervals[k].i1, oracle[k].second) << c.name << " " << k;
      const PositionMean m = AverageWindow(rec, oracle[k].first, oracle[k].second);
      EXPECT_EQ(mem.intervals[k].mean.accel, m.accel) << c.name << " " << k;
      EXPECT_EQ(mem.intervals[k].mean.accel_sem, m.accel_sem) << c.name << " " << k;
      EXPECT_EQ(mem.intervals[k].mean.gyro_sd, m.gyro_sd) << c.name << " " << k;
    }
    SessionTemplateOptions so;
    so.gyro_unit = ValueUnit::kRadPerS;  // rotations integrated: the motions' samples are kept
    const std::string mem_session = ToJson(SessionTemplate(rec, mem, so));
    for (std::size_t block : {std::size_t{1}, std::size_t{997}, std::size_t{1} << 16}) {
      FileSource src(files, ro, block);
      const StaticDetection d = DetectStatic(src, o);
      ExpectSameDetection(mem, d, fmt::format("{} block {}", c.name, block));
      EXPECT_EQ(ToJson(SessionTemplate(src, d, so)), mem_session) << c.name << " block " << block;
    }
  }
}

// The recording's text with `edit` applied to its data lines (1-based, after the header).
std::string EditedCopy(const std::string& from, const std::string& to,
                       const std::function<bool(std::size_t, std::string*)>& keep) {
  std::ifstream in(from);
  std::ofstream out(to);
  std::string line;
  std::getline(in, line);
  out << line << "\n";
  for (std::size_t k = 1; std::getline(in, line); ++k)
    if (keep(k, &line)) out << line << "\n";
  return to;
}

TEST(StaticDetectorStreaming, SkippedBadLinesAndGapsGiveTheSameIntervalsInPassesAsInMemory) {
  const std::string dir = test::FreshSession("st_edit", "--procedure paper24 --imu nav-fog --rate 100 --dwell 20");
  const std::string tmp = test::TempDir("st_edit");
  // A bad line inside a rest and one inside a motion; 40 lines (0.4 s) missing from a rest.
  const std::string bad = EditedCopy(dir + "/imu.csv", tmp + "/bad.csv", [](std::size_t k, std::string* l) {
    if (k == 4000 || k == 20345) *l = "1e5,oops,2,3,4,5,6";
    return true;
  });
  const std::string gap = EditedCopy(dir + "/imu.csv", tmp + "/gap.csv",
                                     [](std::size_t k, std::string*) { return k < 9000 || k >= 9040; });
  for (const std::string& f : {bad, gap}) {
    ReaderOptions ro = ImuCsvReaderOptions();
    ro.skip_bad_lines = true;
    ReadReport rep;
    const Recording rec = ReadRecording({f}, ro, &rep);
    StaticDetectorOptions o;
    o.init_s = 15;  // the first rest lasts 20 s
    const StaticDetection mem = DetectStatic(rec, o);
    FileSource src({f}, ro, 4096);
    const StaticDetection d = DetectStatic(src, o);
    ExpectSameDetection(mem, d, f);
    EXPECT_EQ(src.report().skipped, rep.skipped) << f;
    EXPECT_EQ(src.report().first_skipped, rep.first_skipped) << f;
    EXPECT_EQ(src.report().samples, rep.samples) << f;
  }
  // Without --skip-bad-lines the bad line is the error, as for a read into memory.
  const ReaderOptions strict = ImuCsvReaderOptions();
  std::string mem_error, stream_error;
  try {
    ReadRecording({bad}, strict);
  } catch (const Error& e) {
    mem_error = e.what();
  }
  try {
    FileSource src({bad}, strict);
    StaticDetectorOptions o;
    o.init_s = 15;
    DetectStatic(src, o);
  } catch (const Error& e) {
    stream_error = e.what();
  }
  EXPECT_FALSE(mem_error.empty());
  EXPECT_EQ(stream_error, mem_error);
}

TEST(StaticDetectorStreaming, ErrorsOfAFileInPassesAreThoseOfTheRecordingInMemory) {
  // A moving initial period (the first rest lasts 12 s of --init 30), and a recording shorter than it.
  const std::string tmp = test::TempDir("st_errors");
  for (const auto& [name, rec] : {std::pair{"moving", Synthetic(20, 12, 5, nullptr)},
                                  std::pair{"short", Synthetic(0, 10, 5, nullptr)}}) {
    const std::string f = tmp + "/" + name + ".csv";
    {
      std::ofstream out(f);
      out << "t,gx,gy,gz,ax,ay,az\n";
      for (std::size_t i = 0; i < rec.size(); ++i)
        out << fmt::format("{:.17g},{},{},{},{:.17g},{:.17g},{:.17g}\n", rec.t[i], rec.gyro[i](0), rec.gyro[i](1),
                           rec.gyro[i](2), rec.accel[i](0), rec.accel[i](1), rec.accel[i](2));
    }
    const Recording back = ReadRecording({f}, ImuCsvReaderOptions());
    const std::string want = DetectionError(back);
    FileSource src({f}, ImuCsvReaderOptions(), 333);
    std::string got = "(no error)";
    try {
      DetectStatic(src, {});
    } catch (const Error& e) {
      got = e.what();
    }
    EXPECT_NE(want, "(no error)") << name;
    EXPECT_EQ(got, want) << name;
  }
}

TEST(DetectCli, WritesTheSameFilesForARecordingFileAsForThePipeItIsReadFromIntoMemory) {
  const std::string dir = test::FreshSession("st_cli", "--procedure paper24 --imu nav-fog --rate 100 --dwell 20");
  const std::string tmp = test::TempDir("st_cli");
  const auto file = test::RunCli(fmt::format("detect {0}/imu.csv --out {1}/f.json --write-session {1}/f_session.json "
                                             "--gyro-unit rad/s --init 15 -q", dir, tmp));
  ASSERT_EQ(file.exit_code, 0) << file.err;
  const std::string pipe = fmt::format("cat {0}/imu.csv | {1} detect /dev/stdin --out {2}/p.json --write-session "
                                       "{2}/p_session.json --gyro-unit rad/s --init 15 -q", dir, STRAPCAL_CLI, tmp);
  ASSERT_EQ(std::system(pipe.c_str()), 0);
  auto slurp = [](const std::string& f) {
    std::ifstream in(f);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  std::string f_json = slurp(tmp + "/f.json"), p_json = slurp(tmp + "/p.json");
  ASSERT_FALSE(f_json.empty());
  // Only the source differs.
  const nlohmann::json fj = nlohmann::json::parse(f_json), pj = nlohmann::json::parse(p_json);
  EXPECT_EQ(fj["intervals"], pj["intervals"]);
  EXPECT_EQ(fj["candidates"], pj["candidates"]);
  const nlohmann::json fs = nlohmann::json::parse(slurp(tmp + "/f_session.json")),
                       ps = nlohmann::json::parse(slurp(tmp + "/p_session.json"));
  EXPECT_EQ(fs["positions"], ps["positions"]);
  EXPECT_EQ(fs["rotations"], ps["rotations"]);
  EXPECT_GE(fs["rotations"].size(), 23u);
}

}  // namespace
}  // namespace strapcal
