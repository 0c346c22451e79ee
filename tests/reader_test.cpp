// Tests of the general recording reader (reader.hpp).
#include "strapcal/reader.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fmt/format.h>
#include <bit>
#include <fast_float/fast_float.h>
#include <fstream>
#include <random>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

std::string Write(const std::string& dir, const std::string& name, const std::string& text) {
  const std::string p = dir + "/" + name;
  std::ofstream(p, std::ios::binary) << text;
  return p;
}

std::string ErrorOf(const std::vector<std::string>& files, const ReaderOptions& o) {
  try {
    ReadRecording(files, o);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

const std::string kXsensAcc = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_acc.mat";
const std::string kXsensGyro = std::string(STRAPCAL_TEST_DATA_DIR) + "/imu_tk_xsens/xsens_gyro.mat";

TEST(Reader, ReadsCsvWithHeaderByColumnName) {
  const std::string d = test::TempDir("reader_header");
  const std::string f = Write(d, "r.csv", "# comment\nax,ay,az,time,gx,gy,gz\n1,2,3,0.5,4,5,6\n7,8,9,0.6,10,11,12\n");
  const Recording r = ReadRecording({f}, {});
  ASSERT_EQ(r.size(), 2u);
  EXPECT_DOUBLE_EQ(r.t[0], 0.5);
  EXPECT_EQ(r.gyro[1], Eigen::Vector3d(10, 11, 12));
  EXPECT_EQ(r.accel[0], Eigen::Vector3d(1, 2, 3));
}

TEST(Reader, ReadsWhitespaceWithoutHeaderInDefaultOrder) {
  const std::string d = test::TempDir("reader_ws");
  const std::string f = Write(d, "r.txt", "  1  2 3 4 5 6 7\n\t2 3 4 5 6 7 8\r\n3 4 5 6 7 8 9");
  ReaderOptions o;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 3u);
  EXPECT_EQ(r.accel[2], Eigen::Vector3d(7, 8, 9));
}

TEST(Reader, DetectsSemicolonAndConvertsUnits) {
  const std::string d = test::TempDir("reader_units");
  const std::string f = Write(d, "r.csv", "1000;90;0;0;1;0;0\n2000;0;-180;0;0;0;-1\n");
  ReaderOptions o;
  o.time_unit = TimeUnit::kMs;
  o.gyro_unit = ValueUnit::kDegPerS;
  o.accel_unit = ValueUnit::kG;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_DOUBLE_EQ(r.t[1], 2.0);
  EXPECT_NEAR(r.gyro[0](0), units::kPi / 2, 1e-15);
  EXPECT_NEAR(r.accel[1](2), -9.80665, 1e-12);
}

TEST(Reader, TimeInNanosecondsAndGyroInDegPerHour) {
  const std::string d = test::TempDir("reader_ns");
  const std::string f = Write(d, "r.csv", "t,gx,gy,gz,ax,ay,az\n5000000,3600,0,0,0,0,0\n10000000,0,0,0,0,0,0\n");
  ReaderOptions o;
  o.time_unit = TimeUnit::kNs;
  o.gyro_unit = ValueUnit::kDegPerH;
  const Recording r = ReadRecording({f}, o);
  EXPECT_DOUBLE_EQ(r.t[0], 5e-3);
  EXPECT_NEAR(r.gyro[0](0), units::kDeg, 1e-15);
}

TEST(Reader, MapsColumnsByIndex) {
  const std::string d = test::TempDir("reader_map");
  const std::string f = Write(d, "r.csv", "9,1,2,3,4,5,6,0.1\n9,1,2,3,4,5,6,0.2\n");
  ReaderOptions o;
  o.SetColumns("t=8,gx=2,gy=3,gz=4,ax=5,ay=6,az=7");
  const Recording r = ReadRecording({f}, o);
  EXPECT_DOUBLE_EQ(r.t[1], 0.2);
  EXPECT_EQ(r.gyro[0], Eigen::Vector3d(1, 2, 3));
}

TEST(Reader, ReportsNonNumericFieldWithFileLineAndColumn) {
  const std::string d = test::TempDir("reader_bad");
  const std::string f = Write(d, "r.csv", "0,1,2,3,4,5,6\n1,1,2,n/a,4,5,6\n");
  EXPECT_EQ(ErrorOf({f}, {}), f + ":2:7: column 4 \"gz\" (counts): expected a number, found \"n/a\"");
}

TEST(Reader, ReportsNanAsNotFinite) {
  const std::string d = test::TempDir("reader_nan");
  const std::string f = Write(d, "r.csv", "0,1,2,3,4,5,6\n1,1,2,3,nan,5,6\n");
  EXPECT_EQ(ErrorOf({f}, {}), f + ":2:9: column 5 \"ax\" (counts): expected a finite number, found \"nan\"");
}

TEST(Reader, ReportsWrongFieldCount) {
  const std::string d = test::TempDir("reader_count");
  const std::string f = Write(d, "r.csv", "0,1,2,3,4,5,6\n1,1,2\n");
  EXPECT_EQ(ErrorOf({f}, {}), f + ":2:6: expected 7 fields, found 3");
}

TEST(Reader, ReportsTimeThatDoesNotIncrease) {
  const std::string d = test::TempDir("reader_time");
  const std::string f = Write(d, "r.csv", "0,1,2,3,4,5,6\n0,1,2,3,4,5,6\n");
  EXPECT_EQ(ErrorOf({f}, {}),
            f + ":2:1: time 0 s repeats the previous sample's: remove the duplicated row (--skip-bad-lines skips it)");
  // Out of order: the message says how to sort the rows (headerless comma-separated, time in column 1).
  const std::string g = Write(d, "g.csv", "1,1,2,3,4,5,6\n0.5,1,2,3,4,5,6\n");
  EXPECT_EQ(ErrorOf({g}, {}), g + ":2:1: time 0.5 s is before the previous sample's (1 s): the rows are out of time order; "
                                  "sort them by time first, e.g. sort -t, -k1,1g " + g +
                                  " > sorted (--skip-bad-lines skips such rows instead)");
}

TEST(Reader, SkipsAndCountsBadLinesWhenAsked) {
  const std::string d = test::TempDir("reader_skip");
  const std::string f = Write(d, "r.csv", "0,1,2,3,4,5,6\ngarbage\n1,1,2,3,4,5,6\n2,nan,2,3,4,5,6\n3,1,2,3,4,5,6\n");
  ReaderOptions o;
  o.skip_bad_lines = true;
  ReadReport rep;
  const Recording r = ReadRecording({f}, o, &rep);
  EXPECT_EQ(r.size(), 3u);
  EXPECT_EQ(rep.skipped, 2u);
  EXPECT_EQ(rep.first_skipped[0], f + ":2:1: column 1 \"t\" (s): expected a number, found \"garbage\"");
}

TEST(Reader, EmptyAndMissingFilesAreErrors) {
  const std::string d = test::TempDir("reader_empty");
  const std::string f = Write(d, "e.csv", "");
  EXPECT_EQ(ErrorOf({f}, {}), f + ": empty file; expected lines of numbers (t and 3 or 6 sensor columns)");
  EXPECT_EQ(ErrorOf({d + "/missing.csv"}, {}), d + "/missing.csv: cannot open the file: No such file or directory");
}

TEST(Reader, StreamsWithASmallBufferAndLinesAcrossChunks) {
  const std::string d = test::TempDir("reader_chunks");
  std::string text;
  for (int i = 0; i < 5000; ++i) text += fmt::format("{},{},{},{},{},{},{}\n", i * 0.01, i, -i, 2 * i, 1.5, 2.5, 3.5);
  const std::string f = Write(d, "r.csv", text);
  ReaderOptions o;
  o.chunk_bytes = 4096;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 5000u);
  EXPECT_EQ(r.gyro[4321], Eigen::Vector3d(4321, -4321, 8642));
}

TEST(Reader, ImuTkPairJoinsOnTimestamps) {
  const std::string d = test::TempDir("reader_imutk");
  const std::string a = Write(d, "acc.mat", "   1.0e-02   1   2   3\n   2.0e-02   4   5   6\n");
  const std::string g = Write(d, "gyro.mat", "   1.0e-02   7   8   9\n   2.0e-02   10   11   12\n");
  const Recording r = ReadRecording({a, g}, {});
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r.accel[1], Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(r.gyro[1], Eigen::Vector3d(10, 11, 12));
}

TEST(Reader, ImuTkShorterGyroFileIsAnError) {
  const std::string d = test::TempDir("reader_short");
  const std::string a = Write(d, "acc.mat", "1 1 2 3\n2 4 5 6\n3 4 5 6\n");
  const std::string g = Write(d, "gyro.mat", "1 7 8 9\n2 10 11 12\n");
  EXPECT_EQ(ErrorOf({a, g}, {}), g + ":2: the gyro file ends here (last sample at 2 s) but the accelerometer file "
                                     "continues (" + a + ":3, t = 3 s); the two imu_tk files must hold the same timestamps");
}

TEST(Reader, ImuTkRejectsCommaSeparatedData) {
  const std::string d = test::TempDir("reader_comma");
  const std::string a = Write(d, "acc.mat", "1,1,2,3\n2,1,2,3\n");
  const std::string g = Write(d, "gyro.mat", "1,7,8,9\n2,1,2,3\n");
  ReaderOptions o;
  o.format = RecordingFormat::kImuTk;
  EXPECT_EQ(ErrorOf({a, g}, o), a + ":1: expected 4 whitespace-separated fields per line (t x y z) in the imu_tk "
                                    "format, found 1 in \"1,1,2,3\" (comma-separated data: use --delimiter comma)");
}

TEST(Reader, ColumnsNotMappedAreNeverParsedSoTextColumnsCannotBreakAFile) {
  const std::string d = test::TempDir("reader_text");
  const std::string f = Write(d, "r.csv",
                              "t,section,gx,gy,gz,ax,ay,az,note\n"
                              "0,rest 1,1,2,3,4,5,6,\"a, quoted, note\"\n"
                              "0.5,rest 1,1,2,3,4,5,7,\n"
                              "1,turn,1,2,3,4,5,8,nan\n");
  const Recording r = ReadRecording({f}, {});
  ASSERT_EQ(r.size(), 3u);
  EXPECT_EQ(r.accel[2].z(), 8.0);
  // Mapped, a text column is an error that names it.
  ReaderOptions o;
  o.SetColumns("gx=section");
  EXPECT_EQ(ErrorOf({f}, o), f + ":2:3: column 2 \"section\" (gx, counts): expected a number, found \"rest\"");
  // Without a header, a text column is no header (it is text in every line): map by index.
  const std::string g = Write(d, "g.csv", "0,rest,1,2,3,4,5,6\n0.5,rest,1,2,3,4,5,7\n");
  ReaderOptions h;
  h.SetColumns("t=1,gx=3,gy=4,gz=5,ax=6,ay=7,az=8");
  const Recording rg = ReadRecording({g}, h);
  ASSERT_EQ(rg.size(), 2u);
  EXPECT_EQ(rg.gyro[1], Eigen::Vector3d(1, 2, 3));
}

TEST(Reader, ASampleCounterUnitWithoutItsColumnSaysToMapTheCounterNotToGiveTheRate) {
  const std::string d = test::TempDir("reader_counter");
  const std::string f = Write(d, "r.csv", "n,gx,gy,gz,ax,ay,az\n1,1,2,3,4,5,6\n2,1,2,3,4,5,6\n");
  ReaderOptions o;
  o.rate_hz = 100;
  o.time_unit = TimeUnit::kSamples;
  EXPECT_EQ(ErrorOf({f}, o), f + ":1: expected a column \"t\" in the header, found \"n, gx, gy, gz, ax, ay, az\"; map "
                                 "it with --columns t=NAME (the sample counter that --time-unit samples reads), or drop "
                                 "--time-unit samples: --rate alone numbers the rows");
}

TEST(Reader, ARecordingWithoutTimeGetsTheSampleIndexOverTheRate) {
  const std::string d = test::TempDir("reader_rate");
  const std::string f = Write(d, "r.csv", "gx,gy,gz,ax,ay,az\n1,2,3,4,5,6\n1,2,3,4,5,6\n1,2,3,4,5,6\n");
  ReaderOptions o;
  EXPECT_EQ(ErrorOf({f}, o), f + ":1: expected a column \"t\" in the header, found \"gx, gy, gz, ax, ay, az\"; map it "
                                 "with --columns t=NAME, or give --rate HZ for a recording without time");
  o.rate_hz = 200;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 3u);
  EXPECT_DOUBLE_EQ(r.t[2], 2.0 / 200);
  // Headerless: the six sensor columns come first.
  const std::string g = Write(d, "g.csv", "1,2,3,4,5,6\n1,2,3,4,5,7\n");
  EXPECT_EQ(ReadRecording({g}, o).accel[1].z(), 7.0);
  // A time column mapped with --rate is a sample counter only when said so.
  o.SetColumns("t=1");
  EXPECT_EQ(o.Validate(), "invalid option: --rate 200 and --columns t=1: with --rate the time is sample index / rate "
                          "and no time column is read; give --time-unit samples if column 1 counts samples, or drop --rate");
}

// The time of a recording without a time column is sample index / rate on
// every sample, also past the first rows, where the reader takes the parsed
// rows in blocks (RecordingReader::Read): 1000 rows at 200 Hz, each t
// compared with k / 200 exactly (the same division, so the same double).
TEST(Reader, EverySampleOfALongRecordingWithoutTimeIsItsIndexOverTheRate) {
  const std::string d = test::TempDir("reader_rate_long");
  std::string text = "gx,gy,gz,ax,ay,az\n";
  for (int k = 0; k < 1000; ++k) text += fmt::format("{},0.2,0.3,0.4,0.5,{}\n", k * 1e-3, 9.8 - k * 1e-4);
  const std::string f = Write(d, "r.csv", text);
  ReaderOptions o;
  o.rate_hz = 200;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 1000u);
  int wrong = 0;
  for (std::size_t k = 0; k < r.size(); ++k) {
    const double t = static_cast<double>(k) / 200.0;
    if (r.t[k] != t || r.gyro[k].x() != static_cast<double>(k) * 1e-3 || r.accel[k].z() != 9.8 - static_cast<double>(k) * 1e-4) {
      if (wrong++ < 3) ADD_FAILURE() << "sample " << k << ": t " << r.t[k] << " s (expected " << t << "), gx " << r.gyro[k].x();
    }
  }
  EXPECT_EQ(wrong, 0) << "of 1000 samples";
}

TEST(Reader, ASampleCounterBecomesSecondsThroughTheRate) {
  const std::string d = test::TempDir("reader_counter");
  const std::string f = Write(d, "r.csv", "counter;gx;gy;gz;ax;ay;az\n1000;1;2;3;4;5;6\n1001;1;2;3;4;5;6\n1003;1;2;3;4;5;6\n");
  ReaderOptions o;
  o.SetColumns("t=counter");
  o.time_unit = TimeUnit::kSamples;
  EXPECT_EQ(o.Validate(), "invalid option: time unit samples (a sample counter) needs the sample rate: give --rate HZ");
  o.rate_hz = 100;
  const Recording r = ReadRecording({f}, o);
  ASSERT_EQ(r.size(), 3u);
  EXPECT_DOUBLE_EQ(r.t[0], 10.0);
  EXPECT_DOUBLE_EQ(r.t[2], 10.03);  // a dropped sample keeps its gap
}

TEST(Reader, UnitWordsAreOneListForEveryCommand) {
  const std::string d = test::TempDir("reader_units");
  const std::string f = Write(d, "r.csv", "t,gx,gy,gz,ax,ay,az\n0,1,2,3,1000,0,0\n1,1,2,3,0,1e6,0\n");
  ReaderOptions o;
  o.gyro_unit = ParseValueUnit("deg/s");
  o.accel_unit = ParseValueUnit("mg");
  Recording r = ReadRecording({f}, o);
  EXPECT_DOUBLE_EQ(r.gyro[0].x(), units::kDeg);
  EXPECT_DOUBLE_EQ(r.accel[0].x(), units::kStandardGravity);
  o.accel_unit = ParseValueUnit("ug");
  r = ReadRecording({f}, o);
  EXPECT_DOUBLE_EQ(r.accel[1].y(), units::kStandardGravity);
  o.accel_unit = ValueUnit::kDegPerS;
  EXPECT_EQ(o.Validate(), "invalid option: accel unit = deg/s; expected counts, m/s^2, g, mg or ug");
}

TEST(Reader, ReadsTheXsensPair) {
  ReadReport rep;
  const Recording r = ReadRecording({kXsensAcc, kXsensGyro}, {}, &rep);
  ASSERT_EQ(r.size(), 51175u);
  EXPECT_EQ(rep.skipped, 0u);
  EXPECT_NEAR(r.t.front(), 0.02984, 1e-9);
  EXPECT_NEAR(r.t.back(), 511.718, 1e-3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_GT(r.accel[0](i), 26000);
    EXPECT_GT(r.gyro[0](i), 30000);
  }
}

// The reader's own path for plain decimals must give fast_float's double, bit for bit.
TEST(Reader, ParsesEveryNumberToTheSameDoubleAsFastFloat) {
  std::mt19937_64 rng(17);
  std::vector<std::string> numbers = {"0", "-0", "-0.0", "1.", ".5", "-.5", "+2.5", "9007199254740992",
                                      "9007199254740993", "9007199254740993.0", "0.1", "0.3", "123456789012345678",
                                      "1234567890123456789", "12345678901234567890", "0.0000000000000000000001",
                                      "1e5", "1.5E-3", "-2.5e+300", "4.9406564584124654e-324", "0.09999999999999999",
                                      "1797693134862315.7", "00000000000000000000012.5", "3.14159265358979323846"};
  for (int i = 0; i < 20000; ++i) {
    const int int_digits = static_cast<int>(rng() % 12), frac_digits = static_cast<int>(rng() % 14);
    std::string n = rng() % 3 == 0 ? "-" : "";
    for (int k = 0; k < int_digits; ++k) n += static_cast<char>('0' + rng() % 10);
    if (frac_digits > 0 || int_digits == 0) n += '.';
    for (int k = 0; k < frac_digits; ++k) n += static_cast<char>('0' + rng() % 10);
    if (int_digits + frac_digits == 0) n += '7';
    if (rng() % 10 == 0) n += fmt::format("e{}", static_cast<int>(rng() % 40) - 20);
    numbers.push_back(n);
  }
  std::string text = "v\n";
  for (const std::string& n : numbers) text += n + "\n";
  TableReader r(InMemoryFile{"n.csv", text}, Delimiter::kComma, true, "#");
  TableRow row;
  for (const std::string& n : numbers) {
    ASSERT_TRUE(r.Next(&row)) << n;
    const char* s = n.data() + (n[0] == '+' ? 1 : 0);
    double want = 0;
    fast_float::from_chars(s, n.data() + n.size(), want);
    EXPECT_EQ(std::bit_cast<std::uint64_t>(row.values[0]), std::bit_cast<std::uint64_t>(want)) << n;
  }
  EXPECT_FALSE(r.Next(&row));
}

// The parse split over threads gives the same rows, line numbers, errors and skipped lines as one thread.
TEST(Reader, GivesTheSameRowsAndErrorsWithAnyNumberOfThreads) {
  std::string text = "t,gx,gy,gz,ax,ay,az\n";
  for (int i = 0; i < 60000; ++i) {
    if (i % 9973 == 5) text += "# a comment\n\n";
    if (i % 15013 == 7) text += fmt::format("{},1,2,x{},4,5,6\n", 0.01 * i + 0.001, i);
    text += fmt::format("{:.5f},{},{},{},{},{},{}\r\n", 0.01 * i, 32768 + i % 97, -i % 89, 32512, 33124.5, i, 1e-3 * i);
  }
  const InMemoryFile f{"big.csv", text};
  auto read = [&](unsigned threads, bool skip, ReadReport* rep) {
    ReaderOptions o;
    o.threads = threads;
    o.skip_bad_lines = skip;
    o.chunk_bytes = 1 << 20;
    return ReadRecording({f}, o, rep);
  };
  auto first_error = [&](unsigned threads) {
    try {
      read(threads, false, nullptr);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(first_error(1), "big.csv:11:25: column 4 \"gz\" (counts): expected a number, found \"x7\"");
  for (unsigned threads : {2u, 3u, 8u}) EXPECT_EQ(first_error(threads), first_error(1)) << threads;
  ReadReport one;
  const Recording a = read(1, true, &one);
  EXPECT_EQ(one.skipped, 4u);
  for (unsigned threads : {2u, 5u}) {
    ReadReport rep;
    const Recording b = read(threads, true, &rep);
    ASSERT_EQ(b.size(), a.size());
    EXPECT_EQ(rep.skipped, one.skipped);
    EXPECT_EQ(rep.first_skipped, one.first_skipped);
    EXPECT_EQ(rep.lines, one.lines);
    for (std::size_t i = 0; i < a.size(); ++i) {
      ASSERT_EQ(a.t[i], b.t[i]) << i;
      ASSERT_EQ(a.gyro[i], b.gyro[i]) << i;
      ASSERT_EQ(a.accel[i], b.accel[i]) << i;
    }
  }
}

// What a read gives: the samples (compared bit for bit), the report, or the error.
struct ReadOutcome {
  std::vector<double> values;  // t, gyro, accel of each sample
  ReadReport report;
  std::string error;
};

ReadOutcome OneByOne(const std::vector<std::string>& files, const ReaderOptions& o) {
  ReadOutcome out;
  try {
    RecordingReader r(files, o);
    Sample s;
    while (r.Next(&s)) out.values.insert(out.values.end(), {s.t, s.gyro.x(), s.gyro.y(), s.gyro.z(), s.accel.x(), s.accel.y(), s.accel.z()});
    out.report = r.report();
  } catch (const Error& e) {
    out.error = e.what();
  }
  return out;
}

ReadOutcome InBlocks(const std::vector<std::string>& files, const ReaderOptions& o) {
  ReadOutcome out;
  try {
    const Recording rec = ReadRecording(files, o, &out.report);
    for (std::size_t i = 0; i < rec.t.size(); ++i)
      out.values.insert(out.values.end(), {rec.t[i], rec.gyro[i].x(), rec.gyro[i].y(), rec.gyro[i].z(),
                                           rec.accel[i].x(), rec.accel[i].y(), rec.accel[i].z()});
  } catch (const Error& e) {
    out.error = e.what();
  }
  return out;
}

// RecordingReader::Read into one column per channel, 1000 samples at a time.
ReadOutcome InColumns(const std::vector<std::string>& files, const ReaderOptions& o) {
  ReadOutcome out;
  std::array<std::vector<double>, 7> col;
  try {
    RecordingReader r(files, o);
    std::array<std::vector<double>*, 7> to;
    for (std::size_t c = 0; c < 7; ++c) to[c] = &col[c];
    while (r.Read(to, 1000) > 0) {
    }
    out.report = r.report();
  } catch (const Error& e) {
    out.error = e.what();
  }
  for (std::size_t i = 0; i < col[0].size(); ++i)
    for (std::size_t c = 0; c < 7; ++c) out.values.push_back(col[c][i]);
  return out;
}

void ExpectSameOutcome(const ReadOutcome& a, const ReadOutcome& b, const std::string& what,
                       bool values_with_error = false) {
  EXPECT_EQ(a.error, b.error) << what;
  if (!a.error.empty() && !values_with_error) return;  // ReadRecording keeps no sample then
  ASSERT_EQ(a.values.size(), b.values.size()) << what;
  for (std::size_t i = 0; i < a.values.size(); ++i)
    ASSERT_EQ(std::bit_cast<std::uint64_t>(a.values[i]), std::bit_cast<std::uint64_t>(b.values[i])) << what << " value " << i;
  EXPECT_EQ(a.report.lines, b.report.lines) << what;
  EXPECT_EQ(a.report.samples, b.report.samples) << what;
  EXPECT_EQ(a.report.skipped, b.report.skipped) << what;
  EXPECT_EQ(a.report.first_skipped, b.report.first_skipped) << what;
}

// ReadRecording takes the rows already parsed many at a time, and leaves
// every row that fails a check to Next: a fault deep in a file (past the first
// rows, in a later piece) gives the same samples, skips and messages as Next.
TEST(Reader, ReadsInBlocksWhatNextReadsOneByOne) {
  const std::string d = test::TempDir("reader_blocks");
  const long n = 20000, at = 12345;
  const std::vector<std::pair<std::string, std::string>> faults = {
      {"none", ""}, {"text", "{t},1,2,abc,4,5,6"}, {"repeat", "{p},1,2,3,4,5,6"}, {"back", "{b},1,2,3,4,5,6"},
      {"huge", "{t},1,2,3,4,1e20,6"}, {"gap", "{j},1,2,3,4,5,6"}, {"fields", "{t},1,2,3"},
      {"comment", "# note\n"}, {"zero", "{t},0,0,0,0,0,0"}};
  for (const auto& [name, line] : faults) {
    std::string text = "t,gx,gy,gz,ax,ay,az\n";
    for (long i = 0; i < n; ++i) {
      const double t = 0.01 * static_cast<double>(i);
      if (i == at && !line.empty()) {
        std::string l = line;
        for (const auto& [key, v] : std::vector<std::pair<std::string, double>>{
                 {"{t}", t}, {"{p}", t - 0.01}, {"{b}", t - 0.5}, {"{j}", t + 1e4}})
          if (const auto k = l.find(key); k != std::string::npos) l.replace(k, key.size(), fmt::format("{:.2f}", v));
        text += l + "\n";
        if (name != "comment") continue;
      }
      text += fmt::format("{:.2f},{},{},{},{},{},{}\n", t, 100 + i % 7, -3 - i % 5, 7, 1000 + i % 3, 0.5, -2);
    }
    const std::string f = Write(d, name + ".csv", text);
    for (const bool skip : {false, true})
      for (const unsigned threads : {1u, 3u})
        for (const std::size_t chunk : {std::size_t{1} << 20, std::size_t{4096}}) {
          ReaderOptions o;
          o.skip_bad_lines = skip;
          o.threads = threads;
          o.chunk_bytes = chunk;
          const ReadOutcome ref = OneByOne({f}, o);
          ExpectSameOutcome(ref, InBlocks({f}, o), fmt::format("{} skip={} threads={} chunk={}", name, skip, threads, chunk));
          ExpectSameOutcome(ref, InColumns({f}, o), fmt::format("{} in columns, skip={}", name, skip), true);
          o.required[1] = false;  // gx unmapped: NaN
          o.columns = {"t", "", "gy", "gz", "ax", "ay", "az"};
          ExpectSameOutcome(OneByOne({f}, o), InBlocks({f}, o), fmt::format("{} without gx, skip={}", name, skip));
        }
  }
  // The imu_tk pair: a timestamp of one file with no match in the other, deep in the files.
  for (const bool skip : {false, true}) {
    std::string acc, gyro;
    for (long i = 0; i < n; ++i) {
      const double t = 0.01 * static_cast<double>(i);
      acc += fmt::format("   {:.7e}   {:.7e}   {:.7e}   {:.7e}\n", t, 1.0 + i % 3, 2.0, 9.8);
      gyro += fmt::format("   {:.7e}   {:.7e}   {:.7e}   {:.7e}\n", i == at ? t + 0.003 : t, 0.01, -0.02 * (i % 5), 0.03);
    }
    const std::string a = Write(d, "acc.mat", acc), g = Write(d, "gyro.mat", gyro);
    ReaderOptions o;
    o.skip_bad_lines = skip;
    ExpectSameOutcome(OneByOne({a, g}, o), InBlocks({a, g}, o), fmt::format("imu_tk skip={}", skip));
    ExpectSameOutcome(OneByOne({a, g}, o), InColumns({a, g}, o), fmt::format("imu_tk in columns, skip={}", skip), true);
  }
}

}  // namespace
}  // namespace strapcal
