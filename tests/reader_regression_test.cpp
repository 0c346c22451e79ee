// Regression tests for what fuzzing (fuzz/, docs/reliability.md) and the CLI
// bad-input catalogue found in the readers. Each test: a one-line story, the
// smallest input that showed it, and the behaviour now.
#include <gtest/gtest.h>

#include <functional>
#include <string>

#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_csv.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/session.hpp"

using namespace strapcal;

namespace {

// The message of the strapcal::Error `f` throws; fails if it throws anything else.
std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "not a strapcal::Error: " << e.what();
    return "";
  }
  ADD_FAILURE() << "no exception";
  return "";
}

}  // namespace

// Story: a procedure file holding a JSON list reached the CLI as
// "internal error: [json.exception.type_error.306] cannot use value() with array" (exit 3).
TEST(ReaderRegression, AProcedureThatIsAJsonListIsBadDataNamingTheFile) {
  EXPECT_EQ(ErrorOf([] { ProcedureFromJsonText("[1, 2]", "p.json"); }),
            "p.json: expected a JSON object {\"name\": ..., \"steps\": [...]}");
  EXPECT_EQ(ErrorOf([] { ProcedureFromJsonText("7", "p.json"); }),
            "p.json: expected a JSON object {\"name\": ..., \"steps\": [...]}");
}

// Story: a procedure whose "name" was not a string threw nlohmann's type_error 302 (exit 3).
TEST(ReaderRegression, AProcedureNameThatIsNotAStringIsBadData) {
  EXPECT_EQ(ErrorOf([] { ProcedureFromJsonText(R"({"name": 5, "steps": [{"static": "ENU"}]})", "p.json"); }),
            "p.json: \"name\" must be a string");
}

// Story: binary bytes of a bad imu.csv were echoed raw to the terminal.
TEST(ReaderRegression, ImuCsvEchoesBinaryBytesAsEscapes) {
  EXPECT_EQ(ErrorOf([] { ParseImuCsv(std::string("\x00\xff" "ab\n", 5), "x.csv"); }),
            "x.csv:1: expected a column \"t\" in the header, found \"\\x00\\xffab\"; map it with --columns t=NAME");
  EXPECT_EQ(ErrorOf([] { ParseImuCsv("t,gx,gy,gz,ax,ay,az\n\x01,1,2,3,4,5,6\n", "x.csv"); }),
            "x.csv:2:1: column 1 \"t\" (s): expected a number, found \"\\x01\"");
}

TEST(Printable, KeepsPrintableAsciiEscapesTheRestAndCutsLongText) {
  EXPECT_EQ(Printable("abc"), "abc");
  EXPECT_EQ(Printable(std::string("a\0\\\n\xc3\xa9", 6)), "a\\x00\\x5c\\x0a\\xc3\\xa9");
  EXPECT_EQ(Printable(std::string(50, 'x'), 40), std::string(40, 'x') + "...");
}

TEST(ReaderTextOverloads, ParseTheSameAsTheFileReaders) {
  const Recording r = ParseImuCsv("t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n0.5,1,2,3,4,5,7", "mem.csv");
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r.accel[1].z(), 7.0);
  const Procedure p = ProcedureFromJsonText(R"({"steps": [{"static": "ENU"}, {"static": "UNW"}]})", "dir/six.json");
  EXPECT_EQ(p.name, "six");
  EXPECT_EQ(p.steps.size(), 2u);
  EXPECT_EQ(ErrorOf([] { SessionFromJsonText(R"({"site": 3})", "s.json"); }),
            "s.json: site: expected an object {\"latitude_deg\": ..., \"height_m\": ...}");
}

// Story (fuzz_session, fuzz_imu_model, fuzz_procedure, fuzz_calibration): a
// number too large for a double, e.g. 1e999, made nlohmann::json::parse throw
// out_of_range.406, which no reader caught: "internal error" (exit 3).
TEST(ReaderRegression, ANumberTooLargeForADoubleIsInvalidJsonInEveryJsonReader) {
  const std::string big = "1e999";
  const std::string want = "x.json: not valid JSON: a number too large for a double (beyond 1.8e308)";
  EXPECT_EQ(ErrorOf([&] { SessionFromJsonText("{\"sample_rate_hz\": " + big + "}", "x.json"); }), want);
  EXPECT_EQ(ErrorOf([&] { ImuModelFromJsonText("{\"accel\": {\"bias\": [" + big + "]}}", "x.json"); }), want);
  EXPECT_EQ(ErrorOf([&] { ProcedureFromJsonText("{\"steps\": [{\"duration_s\": " + big + "}]}", "x.json"); }), want);
  EXPECT_EQ(ErrorOf([&] { CalibrationFromJson("{\"version\": " + big + "}", "x.json"); }), want);
}
