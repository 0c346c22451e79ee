#pragma once
/// @file reader.hpp
/// General readers of IMU recordings: delimited text (CSV, semicolon, tab or
/// whitespace separated) with or without a header, and the two-file imu_tk
/// format (`t x y z` per line, one file for the accelerometers and one for
/// the gyros, with the same timestamps). See docs/reader.md.
///
/// Values are converted at the edge: time to s, gyro outputs to rad/s and
/// accelerometer outputs to m/s^2, except for the unit `counts`, which keeps
/// the raw value (times the optional scale) for a calibration to map.
///
/// Reading is streaming: the file is read in chunks of `chunk_bytes`, so a
/// multi-GB log need not fit in memory (see TableReader / RecordingReader).
/// Bad lines are errors (Error with file:line:column, what was expected and
/// what was found) unless `skip_bad_lines` is set; then they are skipped and
/// counted in ReadReport.
#include <array>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "strapcal/recording.hpp"

namespace strapcal {

/// Unit of the time column.
enum class TimeUnit { kS, kMs, kUs, kNs };
const char* ToString(TimeUnit u);                  ///< "s", "ms", "us", "ns"
TimeUnit ParseTimeUnit(const std::string& s);      ///< also "µs"; throws UsageError
double SecondsPer(TimeUnit u);                     ///< 1, 1e-3, 1e-6, 1e-9 (s)

/// Unit of a sensor column.
enum class ValueUnit { kCounts, kRadPerS, kDegPerS, kDegPerH, kMPerS2, kG };
const char* ToString(ValueUnit u);  ///< "counts", "rad/s", "deg/s", "deg/h", "m/s^2", "g"
/// Parses the words of ToString (also "m/s2", "mps2"); throws UsageError.
ValueUnit ParseValueUnit(const std::string& s);
/// SI value of one unit: rad/s for gyro units, m/s^2 for accel units, 1 for counts.
double SiPer(ValueUnit u);
/// True when the unit is a rate (counts counts as both).
bool IsGyroUnit(ValueUnit u);
bool IsAccelUnit(ValueUnit u);

/// Field separator of a text table.
enum class Delimiter { kAuto, kComma, kSemicolon, kTab, kWhitespace };
const char* ToString(Delimiter d);              ///< "auto", "comma", "semicolon", "tab", "whitespace"
Delimiter ParseDelimiter(const std::string& s); ///< the words above or ",", ";"; throws UsageError

/// Recording file formats.
enum class RecordingFormat {
  kAuto,     ///< one file: kTable; two files: kImuTk
  kTable,    ///< one delimited text file with t, gx, gy, gz, ax, ay, az columns
  kImuTk,    ///< two files, accelerometer first: `t x y z` per line, whitespace separated
};
const char* ToString(RecordingFormat f);               ///< "auto", "csv", "imu_tk"
RecordingFormat ParseRecordingFormat(const std::string& s);  ///< also "table", "imu-tk"; throws UsageError

/// Channels of a recording, in the order of ReaderOptions::columns.
inline constexpr std::array<const char*, 7> kChannelNames = {"t", "gx", "gy", "gz", "ax", "ay", "az"};

/// How to read a recording.
struct ReaderOptions {
  RecordingFormat format = RecordingFormat::kAuto;
  Delimiter delimiter = Delimiter::kAuto;  ///< auto: comma, then semicolon, then tab, else whitespace, from the first data line
  /// Header line: nullopt = auto (the first non-comment line is a header when
  /// some field in it is not a number), true = required, false = none.
  std::optional<bool> header;
  /// Lines whose first non-blank character is one of these are comments.
  std::string comment_chars = "#%";
  /// Column of each channel t, gx, gy, gz, ax, ay, az: a header name
  /// (case-insensitive) or a 1-based index ("3"); empty = default: by name
  /// (t|time|timestamp, gx|gyro_x|wx, ..., ax|acc_x|accel_x, ...) when there
  /// is a header, else columns 1..7 in that order. kImuTk: columns 1..4 of each file.
  std::array<std::string, 7> columns;
  TimeUnit time_unit = TimeUnit::kS;
  ValueUnit gyro_unit = ValueUnit::kCounts;
  ValueUnit accel_unit = ValueUnit::kCounts;
  double gyro_scale = 1.0;   ///< multiplies gyro values before the unit conversion (1)
  double accel_scale = 1.0;  ///< multiplies accel values before the unit conversion (1)
  /// Skip and count bad lines (non-numbers, NaN/Inf, wrong field count, time
  /// not increasing, samples missing from one file of a pair) instead of failing.
  bool skip_bad_lines = false;
  std::size_t chunk_bytes = 1 << 20;  ///< read buffer (bytes), >= 4096

  /// Empty when valid, else e.g. "invalid option: chunk_bytes = 12 (bytes); expected >= 4096".
  std::string Validate() const;
  /// Parses a column map "t=time,gx=3,..." into `columns`; throws UsageError.
  void SetColumns(const std::string& spec);
};

/// What a read saw.
struct ReadReport {
  std::size_t lines = 0;          ///< lines read, all files (comments and blank lines included)
  std::size_t samples = 0;        ///< samples kept
  std::size_t skipped = 0;        ///< bad lines or samples skipped (skip_bad_lines)
  std::vector<std::string> first_skipped;  ///< messages of the first 5 skipped lines
  std::string Summary() const;    ///< "51175 samples; 3 bad lines skipped (first: ...)"
};

/// One row of a text table: numeric fields in file order.
struct TableRow {
  long line = 0;                    ///< 1-based line number
  std::vector<double> values;       ///< the parsed fields
};

/// Streaming reader of one delimited numeric text table. Not copyable.
class TableReader {
 public:
  /// Opens the file (Error naming the file when it cannot be opened or is
  /// empty), reads the header when there is one and fixes the delimiter.
  /// Every data line must have the field count of the header (or of the first data line).
  TableReader(const std::string& file, Delimiter delimiter, std::optional<bool> header,
              const std::string& comment_chars, std::size_t chunk_bytes);
  ~TableReader();
  TableReader(const TableReader&) = delete;
  TableReader& operator=(const TableReader&) = delete;

  /// Header names (empty without a header).
  const std::vector<std::string>& header() const { return header_; }
  Delimiter delimiter() const { return delim_; }
  const std::string& file() const { return file_; }
  /// Number of fields of the data lines (from the header or the first data line).
  std::size_t fields() const { return fields_; }

  /// Parses the next data line into `row`. Returns false at end of file.
  /// Throws Error(file, line, column, ...) for a bad line.
  bool Next(TableRow* row);
  /// Lines consumed so far.
  long lines() const { return line_; }
  /// The first data line (for messages) and its line number (0 when the file has none).
  const std::string& first_data() const { return first_data_; }
  long first_data_line() const { return first_data_line_; }

 private:
  bool NextLine(std::string_view* line);
  bool Fill();
  void Parse(std::string_view line, TableRow* row);
  std::string file_;
  std::FILE* f_ = nullptr;
  std::vector<char> buf_;
  std::size_t begin_ = 0, end_ = 0;
  bool eof_ = false;
  long line_ = 0;
  Delimiter delim_ = Delimiter::kAuto;
  std::string comment_;
  std::vector<std::string> header_;
  std::size_t fields_ = 0;
  std::optional<std::string> pending_;  // first data line, read while sniffing
  long pending_line_ = 0;
  std::string first_data_;
  long first_data_line_ = 0;
};

/// One sample in SI units (or counts): time (s), gyro, accel.
struct Sample {
  double t = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();
};

/// Streaming reader of a recording, one file (kTable) or two (kImuTk, accel
/// file first; samples are joined on equal timestamps).
class RecordingReader {
 public:
  /// Throws UsageError for a wrong number of files or bad options, Error for
  /// files that cannot be read, or a header without the mapped columns.
  RecordingReader(const std::vector<std::string>& files, const ReaderOptions& options);
  ~RecordingReader();
  RecordingReader(const RecordingReader&) = delete;
  RecordingReader& operator=(const RecordingReader&) = delete;
  /// Next sample; false at the end. Throws Error for a bad line (unless skipping).
  bool Next(Sample* s);
  const ReadReport& report() const { return report_; }
  RecordingFormat format() const { return format_; }
  /// "file" or "acc_file + gyro_file", for messages.
  std::string source() const;
  /// Length of the first data line of the (first) file (bytes), for size estimates.
  std::size_t first_line_length() const;

 private:
  bool NextTable(Sample* s);
  bool NextImuTk(Sample* s);
  bool ReadTriad(TableReader& r, std::size_t which, double* t, Eigen::Vector3d* v);
  void Skip(const std::string& message);
  std::vector<std::string> files_;
  ReaderOptions o_;
  RecordingFormat format_;
  std::unique_ptr<TableReader> a_, b_;
  std::array<int, 7> col_{};  // 0-based field index per channel
  std::size_t need_fields_ = 0;
  double last_t_ = 0;
  bool have_last_ = false;
  double gyro_factor_ = 1, accel_factor_ = 1, time_factor_ = 1;
  ReadReport report_;
  TableRow row_;
};

/// Reads a whole recording into memory (t in s; gyro and accel in SI or counts).
/// Throws Error when no sample is left, with the first skipped line's message.
Recording ReadRecording(const std::vector<std::string>& files, const ReaderOptions& options,
                        ReadReport* report = nullptr);

}  // namespace strapcal
