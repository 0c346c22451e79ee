#pragma once
/// @file reader.hpp
/// strapcal's one reader of IMU recordings: delimited text (CSV, semicolon,
/// tab or whitespace separated) with or without a header, the two-file imu_tk
/// format (`t x y z` per line, one file for the accelerometers and one for
/// the gyros, with the same timestamps), and presets of them such as
/// strapcal's own `imu.csv` (ImuCsvReaderOptions). See docs/reader.md.
///
/// Values are converted at the edge: time to s, gyro outputs to rad/s and
/// accelerometer outputs to m/s^2, except for the unit `counts`, which keeps
/// the raw value (times the optional scale) for a calibration to map. A
/// recording without a time column gets t = sample index / rate_hz; a sample
/// counter column (time unit `samples`) gets t = counter / rate_hz.
///
/// Only the mapped columns are parsed: other columns (a text column of
/// section names, a temperature) are skipped as text, so they cannot make a
/// file unreadable. Reading is streaming: the file is read in chunks of
/// `chunk_bytes`, so a multi-GB log need not fit in memory (TableReader,
/// RecordingReader). Bad lines are errors (Error with file:line:column, the
/// column's name and unit, what was expected and what was found) unless
/// `skip_bad_lines` is set; then they are skipped and counted in ReadReport.
#include <array>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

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
  /// a field of it is not a number where the next line has one), true =
  /// required, false = none.
  std::optional<bool> header;
  /// Lines whose first non-blank character is one of these are comments.
  std::string comment_chars = "#%";
  /// Column of each channel t, gx, gy, gz, ax, ay, az: a header name
  /// (case-insensitive) or a 1-based index ("3"); empty = default: by name
  /// (t|time|timestamp, gx|gyro_x|wx, ..., ax|acc_x|accel_x, ...) when there
  /// is a header, else columns 1..7 in that order (1..6 for gx..az without a
  /// time column). kImuTk: columns 1..4 of each file.
  std::array<std::string, 7> columns;
  /// Channels that must be found; one that is not required and not found
  /// reads NaN (strapcal allan reads the channels a file has). Default: all.
  std::array<bool, 7> required = {true, true, true, true, true, true, true};
  /// Unit of the time column; kSamples: a sample counter (needs rate_hz).
  TimeUnit time_unit = TimeUnit::kS;
  /// Sample rate (Hz). With time_unit kSamples, t = counter / rate_hz.
  /// Otherwise, when > 0, the recording has no time column (none is read)
  /// and t = sample index / rate_hz. 0 = not given.
  double rate_hz = 0;
  ValueUnit gyro_unit = ValueUnit::kCounts;
  ValueUnit accel_unit = ValueUnit::kCounts;
  double gyro_scale = 1.0;   ///< multiplies gyro values before the unit conversion (1)
  double accel_scale = 1.0;  ///< multiplies accel values before the unit conversion (1)
  /// Skip and count bad lines (non-numbers, NaN/Inf, wrong field count, time
  /// not increasing, samples missing from one file of a pair) instead of failing.
  bool skip_bad_lines = false;
  std::size_t chunk_bytes = 1 << 20;  ///< read buffer (bytes), >= 4096
  /// Threads that parse a chunk's lines in parallel (0 = one per core, at most 8;
  /// 1 = the calling thread only). Rows, messages and their order do not depend on it.
  unsigned threads = 0;

  /// Empty when valid, else e.g. "invalid option: chunk_bytes = 12 (bytes); expected >= 4096".
  std::string Validate() const;
  /// Parses a column map "t=time,gx=3,..." into `columns`; throws UsageError.
  void SetColumns(const std::string& spec);
  /// True when the recording has a time column to read (no rate, or a sample counter).
  bool HasTimeColumn() const { return rate_hz <= 0 || time_unit == TimeUnit::kSamples; }
};

/// strapcal's own recording format `imu.csv` (written by `strapcal simulate`,
/// read for session directories) as a preset: comma-separated, a header line,
/// the columns named exactly t, gx, gy, gz, ax, ay, az (others, such as
/// temp_c, are not read), time in s, outputs in counts.
ReaderOptions ImuCsvReaderOptions();

/// What a read saw.
struct ReadReport {
  std::size_t lines = 0;          ///< lines read, all files (comments and blank lines included)
  std::size_t samples = 0;        ///< samples kept
  std::size_t skipped = 0;        ///< bad lines or samples skipped (skip_bad_lines)
  std::vector<std::string> first_skipped;  ///< messages of the first 5 skipped lines
  std::string Summary() const;    ///< "51175 samples; 3 bad lines skipped (first: ...)"
};

/// A recording file already in memory: `text`, named `name` in messages.
struct InMemoryFile {
  std::string name;
  std::string text;
};

/// One row of a text table: the selected fields (TableReader::Select), by slot.
struct TableRow {
  long line = 0;                    ///< 1-based line number
  std::vector<double> values;       ///< values[slot]; slots of no field keep their value
};

/// Streaming reader of one delimited text table. Not copyable.
/// The longest line a table may have (bytes): a longer one is refused (a binary
/// file, /dev/zero through a pipe), never read into memory whole.
inline constexpr std::size_t kMaxLineBytes = std::size_t{4} << 20;

class TableReader {
 public:
  /// Opens the file (Error naming the file when it cannot be opened or is
  /// empty), reads the header when there is one and fixes the delimiter.
  /// Every data line must have the field count of the first data line.
  TableReader(const std::string& file, Delimiter delimiter, std::optional<bool> header,
              const std::string& comment_chars, std::size_t chunk_bytes);
  /// The same on text in memory.
  TableReader(const InMemoryFile& file, Delimiter delimiter, std::optional<bool> header,
              const std::string& comment_chars);
  ~TableReader();
  TableReader(const TableReader&) = delete;
  TableReader& operator=(const TableReader&) = delete;

  /// Header names (empty without a header).
  const std::vector<std::string>& header() const { return header_; }
  long header_line() const { return header_line_; }  ///< its line number (0 without a header)
  Delimiter delimiter() const { return delim_; }
  const std::string& file() const { return file_; }
  /// Number of fields of the data lines (from the first data line).
  std::size_t fields() const { return fields_; }

  /// Parses only these fields: field f (0-based) goes to values[slot_of_field[f]],
  /// -1 = not parsed (skipped as text). `describe[f]` names field f in messages,
  /// e.g. "\"gyro_x\" (gx, deg/s)". Default: every field, slot = field.
  void Select(std::vector<int> slot_of_field, std::vector<std::string> describe, std::size_t slots);

  /// Parses the next data line into `row`. Returns false at end of file.
  /// Throws Error(file, line, column, ...) for a bad line.
  bool Next(TableRow* row);
  /// The same without a copy: `*values` points at the row's `slots` values,
  /// valid until the next call; `*line` is its 1-based line number.
  bool NextValues(const double** values, long* line);
  /// The rows already parsed after the current one, for a caller that takes
  /// many at once (RecordingReader::Read): `*count` rows of `*stride` values,
  /// row r at values + r·stride holding the selected fields in field order.
  /// False when none is ready (NextValues then parses more or reports the
  /// next bad line). Valid until the next call of any other member.
  bool ParsedRows(const double** values, std::size_t* count, std::size_t* stride) const;
  /// Takes the first `k` rows of ParsedRows as NextValues would have.
  void TakeRows(std::size_t k);
  /// The index of slot `slot` in a row of ParsedRows, or -1 when no field goes to it.
  int ParsedIndex(std::size_t slot) const;
  /// Parse threads (0 = one per core, at most 8); results do not depend on it.
  void SetThreads(unsigned n);
  /// Lines consumed so far.
  long lines() const { return line_; }
  /// Bytes of the file consumed so far (for progress bars).
  std::uint64_t bytes_read() const { return total_read_ - (end_ - begin_); }
  /// The first data line (for messages) and its line number (0 when the file has none).
  const std::string& first_data() const { return first_data_; }
  long first_data_line() const { return first_data_line_; }

 private:
  void Sniff(Delimiter delimiter, std::optional<bool> header);
  bool NextLine(std::string_view* line);
  bool Fill();
  // Rows parsed from a run of whole lines [begin, end); line numbers are
  // local (1 = the run's first line) until the run is served.
  struct Piece {
    const char* begin = nullptr;
    const char* end = nullptr;
    std::vector<double> values;      // rows × slots_
    std::vector<long> lines;         // local line number of each row
    long lines_used = 0;             // lines consumed, the failed one included
    std::optional<Error> failure;    // the first bad line (local line number); rows stop there
    const char* resume = nullptr;    // after a failure: the next line
  };
  void ParsePiece(Piece* piece) const;
  bool FillPieces();
  void Parse(std::string_view line, long line_no, double* out) const;
  [[noreturn]] void NotANumber(long line_no, std::size_t field, const char* start, const char* p,
                               const char* end) const;
  std::string Describe(std::size_t field) const;
  std::string file_;
  std::FILE* f_ = nullptr;
  std::vector<char> buf_;
  std::size_t begin_ = 0, end_ = 0;
  std::uint64_t total_read_ = 0;
  bool eof_ = false;
  long line_ = 0;
  Delimiter delim_ = Delimiter::kAuto;
  std::string comment_;
  std::vector<std::string> header_;
  long header_line_ = 0;
  std::size_t fields_ = 0;
  std::vector<std::pair<std::string, long>> pending_;  // data lines read while sniffing, in order
  std::size_t next_pending_ = 0;
  std::vector<double> pending_row_;
  std::string first_data_;
  long first_data_line_ = 0;
  std::vector<int> slot_;
  std::vector<std::string> describe_;
  std::size_t slots_ = 0;
  unsigned threads_ = 1;
  std::vector<Piece> pieces_;  // the current chunk's lines, in order
  std::size_t piece_ = 0, row_ = 0;
  long base_ = 0;              // lines before the current piece
};

/// Plausibility (docs/reader.md): values and times no sensor gives are errors
/// naming the file and line, even with skip_bad_lines for a gap. A time beyond
/// this (s) is a time in other units read as s, or a corrupt field.
inline constexpr double kMaxPlausibleTimeS = 1e10;
/// A gyro or accelerometer value beyond this (in its unit after scale and
/// conversion) is an overflowed or corrupt field.
inline constexpr double kMaxPlausibleValue = 1e15;
/// A step between two samples of more than this many times the typical
/// interval (the median of the first 15) is a clock jump or a lost stretch.
inline constexpr double kMaxGapIntervals = 1000;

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
  /// The same on files in memory.
  RecordingReader(const std::vector<InMemoryFile>& files, const ReaderOptions& options);
  ~RecordingReader();
  RecordingReader(const RecordingReader&) = delete;
  RecordingReader& operator=(const RecordingReader&) = delete;
  /// Next sample; false at the end. Throws Error for a bad line (unless skipping).
  bool Next(Sample* s);
  /// Appends up to `max` samples to the columns (the same samples, checks,
  /// messages and skips as Next, without its cost per sample); returns how
  /// many were appended, 0 at the end.
  std::size_t Read(std::vector<double>* t, std::vector<Eigen::Vector3d>* gyro, std::vector<Eigen::Vector3d>* accel,
                   std::size_t max);
  /// The same into one column per channel (index into kChannelNames: t, gx, ...
  /// az); a channel whose column is nullptr is not kept.
  std::size_t Read(const std::array<std::vector<double>*, 7>& columns, std::size_t max);
  const ReadReport& report() const { return report_; }
  RecordingFormat format() const { return format_; }
  /// "file" or "acc_file + gyro_file", for messages.
  std::string source() const;
  /// Length of the first data line of the (first) file (bytes), for size estimates.
  std::size_t first_line_length() const;
  /// True when channel c (index into kChannelNames) has a column; t also when
  /// it comes from the sample rate.
  bool has_channel(std::size_t c) const { return c == 0 || col_[c] >= 0; }
  /// Bytes consumed of all files so far (for progress bars).
  std::uint64_t bytes_read() const;
  /// What the (first) file holds, for messages: its header, or its field count.
  std::string describe_columns() const;

 private:
  void Init(std::size_t n_files);
  void MapTableColumns();
  bool NextTable(Sample* s);
  bool NextImuTk(Sample* s);
  bool ReadTriad(TableReader& r, double* t, Eigen::Vector3d* v);
  bool CheckTime(double t, const TableReader& r, long line);
  template <class Sink>
  std::size_t ReadParsed(Sink& sink, std::size_t max);
  template <class Sink>
  std::size_t ReadInto(Sink& sink, std::size_t max);
  std::string SortAdvice(const TableReader& r, int time_field) const;
  void Skip(const std::string& message);
  std::vector<std::string> files_;
  ReaderOptions o_;
  RecordingFormat format_;
  std::unique_ptr<TableReader> a_, b_;
  std::array<int, 7> col_{};  // 0-based field index per channel, -1 = none
  double last_t_ = 0;
  bool have_last_ = false;
  std::size_t rows_ = 0;      // data rows read (for t = index / rate)
  double gyro_factor_ = 1, accel_factor_ = 1, time_factor_ = 1;
  ReadReport report_;
  TableRow row_;
  struct Plausibility;  // the checks of values and times no sensor gives (reader.cpp, docs/reader.md)
  std::unique_ptr<Plausibility> plausible_;
};

/// A block of samples of a SampleSource: `n` times (s), gyro and accel outputs.
struct SampleBlock {
  const double* t = nullptr;
  const Eigen::Vector3d* gyro = nullptr;
  const Eigen::Vector3d* accel = nullptr;
  std::size_t n = 0;
};

/// The samples of a recording in passes, block by block, for a consumer that
/// reads them more than once instead of holding them (DetectStatic,
/// docs/detect.md#memory). Every pass gives the same samples in order.
class SampleSource {
 public:
  virtual ~SampleSource() = default;
  /// Starts a pass (the first pass starts without it).
  virtual void Rewind() = 0;
  /// The next block, valid until the next call; false at the end of the pass.
  /// A file's bad line throws Error (unless skipped) in the first pass.
  virtual bool Next(SampleBlock* block) = 0;
  /// The recording's name for messages (Recording::source).
  virtual std::string source() const = 0;
};

/// A recording in memory as a SampleSource: one block, no copy.
class RecordingSource : public SampleSource {
 public:
  explicit RecordingSource(const Recording& rec) : rec_(rec) {}
  void Rewind() override { done_ = false; }
  bool Next(SampleBlock* block) override;
  std::string source() const override { return rec_.source; }

 private:
  const Recording& rec_;
  bool done_ = false;
};

/// Recording files as a SampleSource: each pass reads the files again through
/// a RecordingReader, `block_samples` samples at a time, so memory does not
/// grow with the recording. A worker thread parses the next block while the
/// caller works on this one (two blocks in memory); errors reach the caller
/// in order, after the blocks before them. Not for a pipe (stdin): it cannot
/// be read twice. The first pass throws Error when no sample is left, as
/// ReadRecording does.
class FileSource : public SampleSource {
 public:
  FileSource(std::vector<std::string> files, ReaderOptions options, std::size_t block_samples = 1 << 16);
  ~FileSource() override;
  void Rewind() override;
  bool Next(SampleBlock* block) override;
  std::string source() const override { return source_; }
  /// What the first pass read (skipped lines and their messages).
  const ReadReport& report() const { return report_; }

 private:
  struct Prefetch;  // the worker thread and its two blocks (reader.cpp)
  void Stop();
  std::vector<std::string> files_;
  ReaderOptions options_;
  std::size_t block_;
  std::unique_ptr<RecordingReader> reader_;
  std::string source_;
  bool first_pass_ = true, started_ = false, ended_ = false;
  std::size_t samples_ = 0;  // in this pass
  ReadReport report_;
  std::unique_ptr<Prefetch> prefetch_;
};

/// Reads a whole recording into memory (t in s; gyro and accel in SI or counts);
/// the recording's `source` names the file(s).
/// Throws Error when no sample is left, with the first skipped line's message.
Recording ReadRecording(const std::vector<std::string>& files, const ReaderOptions& options,
                        ReadReport* report = nullptr);
/// The same on files in memory.
Recording ReadRecording(const std::vector<InMemoryFile>& files, const ReaderOptions& options,
                        ReadReport* report = nullptr);

}  // namespace strapcal
