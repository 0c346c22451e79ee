// Tests of the still spans of a long record (still_spans.hpp) and of
// `strapcal allan`'s motion warning and --rest K.
#include "strapcal/still_spans.hpp"

#include <gtest/gtest.h>

#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>

#include "strapcal/error.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/simulator.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

struct Channels {
  std::vector<double> x, y, z;
};

// White accelerometer noise (m/s^2) with bursts of motion over [t0, t1) (s): the truth.
Channels Synthetic(std::uint64_t seed, double rate_hz, double length_s, const std::vector<std::pair<double, double>>& moves) {
  Rng rng(seed);
  Channels c;
  const auto n = static_cast<std::size_t>(length_s * rate_hz);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / rate_hz;
    double m = 0;
    for (const auto& [t0, t1] : moves)
      if (t >= t0 && t < t1) m = 2.0 * std::sin(6.0 * (t - t0));  // a hand's 1 Hz swing, 2 m/s^2
    c.x.push_back(0.01 * rng.Gaussian() + m);
    c.y.push_back(0.01 * rng.Gaussian() - 0.5 * m);
    c.z.push_back(9.8 + 0.01 * rng.Gaussian());
  }
  return c;
}

// Noise alone, over 5 seeds and 20 minutes at 100 Hz: one span, the whole record
// but the window's half and the trim at each end (a false motion would split it).
TEST(StillSpans, NoiseAloneIsOneSpanOverTheWholeRecord) {
  for (std::uint64_t seed : {1, 2, 3, 4, 5}) {
    const Channels c = Synthetic(seed, 100, 1200, {});
    const auto s = StillSpans(c.x, c.y, c.z, 100);
    ASSERT_EQ(s.size(), 1u) << "seed " << seed;
    EXPECT_EQ(s[0].i0, 50u + 25u);  // h = 50 samples, trim 0.25 s
    EXPECT_EQ(s[0].i1, c.x.size() - 50 - 25);
  }
}

// Three motions: four spans, each inside its true rest and within the window's
// half plus the trim of its ends (the variance window sees a motion h samples early).
TEST(StillSpans, FindsEachRestBetweenMotionsWithinTheWindowOfItsEnds) {
  const std::vector<std::pair<double, double>> moves = {{100, 103}, {250, 251.5}, {400, 410}};
  const Channels c = Synthetic(7, 100, 600, moves);
  const auto s = StillSpans(c.x, c.y, c.z, 100);
  ASSERT_EQ(s.size(), 4u);
  const double rest[4][2] = {{0, 100}, {103, 250}, {251.5, 400}, {410, 600}};
  const double slack = 0.5 + 0.25 + 0.02;  // window, trim, a sample
  for (int k = 0; k < 4; ++k) {
    const double t0 = s[k].i0 / 100.0, t1 = s[k].i1 / 100.0;
    EXPECT_GE(t0, rest[k][0]) << k;
    EXPECT_LE(t1, rest[k][1]) << k;
    EXPECT_LE(t0 - rest[k][0], slack) << k;
    EXPECT_LE(rest[k][1] - t1, slack) << k;
  }
}

TEST(StillSpans, RefusesInvalidOptionsAndChannelsOfDifferentLengths) {
  const std::vector<double> a(200, 1.0), b(199, 1.0);
  EXPECT_THROW(StillSpans(a, a, b, 100), UsageError);
  StillSpanOptions o;
  o.multiplier = 1;
  EXPECT_EQ(o.Validate(), "invalid option: multiplier = 1 (1); expected > 1");
  EXPECT_TRUE(StillSpans(std::vector<double>(50, 0.0), std::vector<double>(50, 0.0), std::vector<double>(50, 0.0), 100).empty());
}

// strapcal allan on a simulated multi-pose recording (36 rests, the first of
// 10 s): a warning that names --rest, and --rest 1 computes on the first rest only.
TEST(AllanCli, WarnsWhenTheRecordingMovesAndRestOneUsesTheFirstRestOnly) {
  const std::string d = test::TempDir("allan_rest");
  ASSERT_EQ(test::RunCli(fmt::format("simulate --procedure multi-pose --imu mems --rate 100 -q --out {}/s", d)).exit_code, 0);
  const std::string units = "--gyro-unit counts --accel-unit counts";
  const auto all = test::RunCli(fmt::format("allan {0}/s/imu.csv {1} --quiet --out {0}/a.json", d, units));
  ASSERT_EQ(all.exit_code, 0) << all.err;
  EXPECT_NE(all.err.find("the recording moves, 36 rests and motion"), std::string::npos) << all.err;
  EXPECT_NE(all.err.find("give --rest K (1 to 36)"), std::string::npos) << all.err;
  const auto one = test::RunCli(fmt::format("allan {0}/s/imu.csv {1} --rest 1 --quiet --out {0}/r.json", d, units));
  ASSERT_EQ(one.exit_code, 0) << one.err;
  EXPECT_EQ(one.err.find("moves"), std::string::npos) << one.err;
  std::ifstream f(d + "/r.json");
  const nlohmann::json j = nlohmann::json::parse(f);
  EXPECT_EQ(j["rest"]["k"], 1);
  EXPECT_EQ(j["rest"]["of"], 36);
  const double t0 = j["rest"]["t0_s"], t1 = j["rest"]["t1_s"];
  EXPECT_GE(t0, 0.0);
  EXPECT_LE(t0, 0.8);
  EXPECT_LE(t1, 10.0);
  EXPECT_GE(t1, 9.0);
  EXPECT_EQ(j["samples"].get<double>(), std::round((t1 - t0) * 100));
}

}  // namespace
}  // namespace strapcal
