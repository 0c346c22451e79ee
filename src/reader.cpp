#include "strapcal/reader.hpp"

#include <fast_float/fast_float.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <thread>

#include "parallel.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/paths.hpp"

namespace strapcal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string Lower(std::string_view s) {
  std::string r(s);
  for (char& c : r) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return r;
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

char DelimChar(Delimiter d) {
  switch (d) {
    case Delimiter::kComma: return ',';
    case Delimiter::kSemicolon: return ';';
    case Delimiter::kTab: return '\t';
    default: return ' ';
  }
}

// Exact powers of ten (every one up to 1e22 is a double).
constexpr double kPow10[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                             1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

// The common case of a recording, [-]digits[.digits] without an exponent and
// with at most 19 digits whose value is below 2^53: the digits as an integer
// and 10^(fraction digits) are exact doubles, so one IEEE division is the
// correctly rounded value (Clinger 1990), the same double fast_float returns.
// Returns nullptr for anything else (the caller asks fast_float).
// Appends the run of digits at s to m (m = m·10^k + digits); returns its end.
// Eight bytes at a time where the line has them (one load, one test for the
// digits' count, three multiplies), else byte by byte.
inline const char* Digits(const char* s, const char* end, std::uint64_t* m) {
  std::uint64_t acc = *m;
  while (end - s >= 8) {
    std::uint64_t w;
    std::memcpy(&w, s, 8);
    // A byte's high bit set: not '0'..'9' (the lowest such byte is exact; borrows only go upward).
    const std::uint64_t bad = ((w + 0x4646464646464646) | (w - 0x3030303030303030)) & 0x8080808080808080;
    const int n = bad == 0 ? 8 : __builtin_ctzll(bad) / 8;
    if (n == 0) break;
    std::uint64_t x = (w - 0x3030303030303030) << (8 * (8 - n));  // the n digits last, zeros first
    x = (x * 10) + (x >> 8);
    x = (((x & 0x000000FF000000FF) * (100 + (1000000ULL << 32))) +
         (((x >> 16) & 0x000000FF000000FF) * (1 + (10000ULL << 32)))) >> 32;
    static constexpr std::uint64_t kScale[] = {1, 10, 100, 1000, 10000, 100000, 1000000, 10000000, 100000000};
    acc = acc * kScale[n] + x;  // wraps for > 19 digits; the caller's digit count refuses those
    s += n;
    if (n < 8) {
      *m = acc;
      return s;
    }
  }
  while (s < end && static_cast<unsigned char>(*s - '0') < 10) acc = acc * 10 + static_cast<unsigned>(*s++ - '0');
  *m = acc;
  return s;
}

inline const char* ParseSimpleDecimal(const char* s, const char* end, double* v) {
  const bool neg = s < end && *s == '-';
  if (neg) ++s;
  const char* const d0 = s;
  std::uint64_t m = 0;
  s = Digits(s, end, &m);
  std::ptrdiff_t digits = s - d0, frac = 0;
  if (s < end && *s == '.') {
    const char* const f0 = ++s;
    s = Digits(s, end, &m);
    frac = s - f0;
    digits += frac;
  }
  if (digits == 0 || digits > 19 || m > (std::uint64_t{1} << 53)) return nullptr;
  if (s < end && (*s == 'e' || *s == 'E')) return nullptr;
  const double x = frac ? static_cast<double>(m) / kPow10[frac] : static_cast<double>(m);
  *v = neg ? -x : x;
  return s;
}

// Parses one number at p (a leading '+' is accepted). Returns the end or nullptr.
const char* ParseNumber(const char* p, const char* end, double* v) {
  const char* s = p;
  if (s < end && *s == '+') ++s;
  if (const char* e = ParseSimpleDecimal(s, end, v)) return e;
  auto r = fast_float::from_chars(s, end, *v);
  if (r.ec != std::errc() && r.ec != std::errc::result_out_of_range) return nullptr;
  return r.ptr;
}

// Fields of a line (header names, or data for sniffing); quotes around a field are removed.
std::vector<std::string> SplitFields(std::string_view line, Delimiter d) {
  std::vector<std::string> out;
  if (d == Delimiter::kWhitespace) {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
      std::size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
      if (j > i) out.emplace_back(line.substr(i, j - i));
      i = j;
    }
  } else {
    const char c = DelimChar(d);
    std::size_t i = 0;
    while (true) {
      std::size_t j = i;
      // A quoted field may hold the delimiter.
      const std::size_t q = line.find_first_not_of(" \t", i);
      if (q != std::string_view::npos && line[q] == '"') {
        j = q + 1;
        while (j < line.size() && !(line[j] == '"' && (j + 1 >= line.size() || line[j + 1] != '"'))) j += line[j] == '"' ? 2 : 1;
        j = line.find(c, j);
      } else {
        j = line.find(c, i);
      }
      std::string_view f = Trim(line.substr(i, j == std::string_view::npos ? std::string_view::npos : j - i));
      if (f.size() >= 2 && f.front() == '"' && f.back() == '"') f = f.substr(1, f.size() - 2);
      out.emplace_back(f);
      if (j == std::string_view::npos) break;
      i = j + 1;
    }
  }
  return out;
}

bool IsNumber(const std::string& f) {
  double v;
  const char* e = ParseNumber(f.data(), f.data() + f.size(), &v);
  return e != nullptr && e == f.data() + f.size();
}

const std::array<std::vector<std::string>, 7> kAliases = {{
    {"t", "time", "timestamp", "time_s", "t_s", "stamp"},
    {"gx", "gyro_x", "gyr_x", "wx", "omega_x", "gyrox"},
    {"gy", "gyro_y", "gyr_y", "wy", "omega_y", "gyroy"},
    {"gz", "gyro_z", "gyr_z", "wz", "omega_z", "gyroz"},
    {"ax", "acc_x", "accel_x", "fx", "accx"},
    {"ay", "acc_y", "accel_y", "fy", "accy"},
    {"az", "acc_z", "accel_z", "fz", "accz"},
}};

// The shell command that sorts a table by its time column (1-based), for messages.
std::string SortCommand(const std::string& file, Delimiter d, int time_field, long header_line) {
  const std::string t = d == Delimiter::kComma ? "-t, " : d == Delimiter::kSemicolon ? "-t';' "
                                                       : d == Delimiter::kTab       ? "-t$'\\t' " : "";
  const std::string key = fmt::format("-k{},{}g", time_field, time_field);
  if (header_line > 0)
    return fmt::format("(head -n {} {}; tail -n +{} {} | sort {}{}) > sorted", header_line, file, header_line + 1,
                       file, t, key);
  return fmt::format("sort {}{} {} > sorted", t, key, file);
}

// A header for messages: "t, gx, ..." quoted and escaped.
std::string Quoted(const std::vector<std::string>& h) {
  return "\"" + Printable(fmt::format("{}", fmt::join(h, ", ")), 200) + "\"";
}

}  // namespace

const char* ToString(Delimiter d) {
  switch (d) {
    case Delimiter::kAuto: return "auto";
    case Delimiter::kComma: return "comma";
    case Delimiter::kSemicolon: return "semicolon";
    case Delimiter::kTab: return "tab";
    case Delimiter::kWhitespace: return "whitespace";
  }
  return "?";
}
Delimiter ParseDelimiter(const std::string& s) {
  if (s == "auto") return Delimiter::kAuto;
  if (s == "comma" || s == ",") return Delimiter::kComma;
  if (s == "semicolon" || s == ";") return Delimiter::kSemicolon;
  if (s == "tab" || s == "\\t") return Delimiter::kTab;
  if (s == "whitespace" || s == "space" || s == " ") return Delimiter::kWhitespace;
  throw UsageError(fmt::format("unknown delimiter \"{}\"; expected auto, comma, semicolon, tab or whitespace", s));
}

const char* ToString(RecordingFormat f) {
  switch (f) {
    case RecordingFormat::kAuto: return "auto";
    case RecordingFormat::kTable: return "csv";
    case RecordingFormat::kImuTk: return "imu_tk";
  }
  return "?";
}
RecordingFormat ParseRecordingFormat(const std::string& s) {
  if (s == "auto") return RecordingFormat::kAuto;
  if (s == "csv" || s == "table" || s == "text") return RecordingFormat::kTable;
  if (s == "imu_tk" || s == "imu-tk" || s == "imutk") return RecordingFormat::kImuTk;
  throw UsageError(fmt::format("unknown format \"{}\"; expected auto, csv or imu_tk", s));
}

std::string ReaderOptions::Validate() const {
  if (chunk_bytes < 4096) return fmt::format("invalid option: chunk_bytes = {} (bytes); expected >= 4096", chunk_bytes);
  if (!IsGyroUnit(gyro_unit))
    return fmt::format("invalid option: gyro unit = {}; expected {}", ToString(gyro_unit), UnitWords(true));
  if (!IsAccelUnit(accel_unit))
    return fmt::format("invalid option: accel unit = {}; expected {}", ToString(accel_unit), UnitWords(false));
  if (!std::isfinite(gyro_scale) || gyro_scale == 0)
    return fmt::format("invalid option: gyro_scale = {} (1); expected finite and non-zero", gyro_scale);
  if (!std::isfinite(accel_scale) || accel_scale == 0)
    return fmt::format("invalid option: accel_scale = {} (1); expected finite and non-zero", accel_scale);
  if (!(rate_hz >= 0) || !std::isfinite(rate_hz))
    return fmt::format("invalid option: rate = {} (Hz); expected > 0, or 0 for a recording with a time column", rate_hz);
  if (time_unit == TimeUnit::kSamples && !(rate_hz > 0))
    return "invalid option: time unit samples (a sample counter) needs the sample rate: give --rate HZ";
  if (rate_hz > 0 && time_unit != TimeUnit::kSamples && !columns[0].empty())
    return fmt::format("invalid option: --rate {} and --columns t={}: with --rate the time is sample index / rate and no "
                       "time column is read; give --time-unit samples if column {} counts samples, or drop --rate",
                       rate_hz, columns[0], columns[0]);
  return {};
}

void ReaderOptions::SetColumns(const std::string& spec) {
  std::size_t i = 0;
  std::array<bool, 7> mapped{};  // a channel mapped twice: the second would silently win
  while (i <= spec.size()) {
    std::size_t j = spec.find(',', i);
    if (j == std::string::npos) j = spec.size();
    const std::string item(Trim(std::string_view(spec).substr(i, j - i)));
    if (!item.empty()) {
      const std::size_t eq = item.find('=');
      if (eq == std::string::npos)
        throw UsageError(fmt::format("invalid column map item \"{}\"; expected CHANNEL=NAME or CHANNEL=INDEX, "
                                     "e.g. t=time,gx=4", item));
      const std::string ch = Lower(item.substr(0, eq));
      const auto it = std::find(kChannelNames.begin(), kChannelNames.end(), ch);
      if (it == kChannelNames.end())
        throw UsageError(fmt::format("invalid column map: unknown channel \"{}\"; expected t, gx, gy, gz, ax, ay or az", ch));
      const std::string col(Trim(std::string_view(item).substr(eq + 1)));
      if (col.empty()) throw UsageError(fmt::format("invalid column map item \"{}\": no column after \"=\"", item));
      const auto c = static_cast<std::size_t>(it - kChannelNames.begin());
      if (mapped[c]) throw UsageError(fmt::format("invalid column map: channel {} is mapped twice; map each once", ch));
      mapped[c] = true;
      columns[c] = col;
    }
    i = j + 1;
  }
}

ReaderOptions ImuCsvReaderOptions() {
  ReaderOptions o;
  o.format = RecordingFormat::kTable;
  o.delimiter = Delimiter::kComma;
  o.header = true;
  for (std::size_t c = 0; c < 7; ++c) o.columns[c] = kChannelNames[c];
  return o;
}

std::string ReadReport::Summary() const {
  std::string s = fmt::format("{} samples", samples);
  if (skipped) {
    s += fmt::format("; {} bad lines skipped", skipped);
    if (!first_skipped.empty()) s += fmt::format(" (first: {})", first_skipped.front());
  }
  return s;
}

// ---------------------------------------------------------------- TableReader

TableReader::TableReader(const std::string& file, Delimiter delimiter, std::optional<bool> header,
                         const std::string& comment_chars, std::size_t chunk_bytes)
    : file_(file), buf_(std::max<std::size_t>(chunk_bytes, 4096)), comment_(comment_chars) {
  CheckInputPath(file, PathKind::kFile);
  f_ = std::fopen(file.c_str(), "rb");
  if (f_ == nullptr) throw Error(file, 0, 0, fmt::format("cannot open the file: {}", std::strerror(errno)));
  SetThreads(0);
  Sniff(delimiter, header);
}

TableReader::TableReader(const InMemoryFile& file, Delimiter delimiter, std::optional<bool> header,
                         const std::string& comment_chars)
    : file_(file.name), buf_(file.text.begin(), file.text.end()), comment_(comment_chars) {
  end_ = buf_.size();
  total_read_ = end_;
  eof_ = true;
  SetThreads(0);
  Sniff(delimiter, header);
}

void TableReader::Sniff(Delimiter delimiter, std::optional<bool> header) {
  delim_ = delimiter;
  // The first two non-comment lines: the header (when there is one) and data.
  std::vector<std::pair<std::string, long>> lines;
  std::string_view line;
  bool any = false;
  while (lines.size() < 2 && NextLine(&line)) {
    any = true;
    const std::string_view t = Trim(line);
    if (t.empty() || comment_.find(t.front()) != std::string::npos) continue;
    lines.emplace_back(std::string(t), line_);
  }
  if (lines.empty())
    throw Error(file_, 0, 0, any ? "no data: the file holds only blank or comment lines"
                            : header.value_or(false)
                                ? "empty file; expected a header line naming the columns, then lines of numbers"
                                : "empty file; expected lines of numbers (t and 3 or 6 sensor columns)");
  const std::string& first = lines[0].first;
  if (delim_ == Delimiter::kAuto) {
    if (first.find(',') != std::string::npos) delim_ = Delimiter::kComma;
    else if (first.find(';') != std::string::npos) delim_ = Delimiter::kSemicolon;
    else if (first.find('\t') != std::string::npos && first.find(' ') == std::string::npos) delim_ = Delimiter::kTab;
    else delim_ = Delimiter::kWhitespace;
  }
  bool is_header = false;
  if (header) {
    is_header = *header;
  } else {
    // A header has a name where the data have a number; a text column is text in both.
    const std::vector<std::string> f0 = SplitFields(first, delim_);
    const std::vector<std::string> f1 =
        lines.size() > 1 ? SplitFields(lines[1].first, delim_) : std::vector<std::string>{};
    for (std::size_t i = 0; i < f0.size() && !is_header; ++i)
      if (!IsNumber(f0[i])) is_header = lines.size() < 2 || (i < f1.size() && IsNumber(f1[i]));
  }
  if (is_header) {
    header_ = SplitFields(first, delim_);
    header_line_ = lines[0].second;
    lines.erase(lines.begin());
    if (lines.empty()) {  // the data line after the header, if any
      while (NextLine(&line)) {
        const std::string_view t = Trim(line);
        if (t.empty() || comment_.find(t.front()) != std::string::npos) continue;
        lines.emplace_back(std::string(t), line_);
        break;
      }
    }
  }
  pending_ = std::move(lines);
  base_ = line_;
  if (!pending_.empty()) {
    first_data_ = pending_[0].first;
    first_data_line_ = pending_[0].second;
    fields_ = SplitFields(first_data_, delim_).size();
  } else {
    fields_ = header_.size();
  }
  std::vector<int> all(fields_);
  for (std::size_t f = 0; f < fields_; ++f) all[f] = static_cast<int>(f);
  Select(std::move(all), {}, fields_);
}

TableReader::~TableReader() {
  if (f_) std::fclose(f_);
}

void TableReader::Select(std::vector<int> slot_of_field, std::vector<std::string> describe, std::size_t slots) {
  slot_ = std::move(slot_of_field);
  slot_.resize(fields_, -1);
  slot_.push_back(-2);  // past the last field: "too many fields"
  describe_ = std::move(describe);
  describe_.resize(fields_);
  slots_ = slots;
  pending_row_.clear();
}

bool TableReader::Fill() {
  if (eof_) return false;
  if (begin_ > 0) {
    std::memmove(buf_.data(), buf_.data() + begin_, end_ - begin_);
    end_ -= begin_;
    begin_ = 0;
  }
  if (end_ == buf_.size()) buf_.resize(buf_.size() * 2);  // a line longer than the buffer
  const std::size_t n = std::fread(buf_.data() + end_, 1, buf_.size() - end_, f_);
  if (n == 0) {
    if (std::ferror(f_)) throw Error(file_, line_ + 1, 0, fmt::format("read error: {}", std::strerror(errno)));
    eof_ = true;
    return false;
  }
  end_ += n;
  total_read_ += n;
  return true;
}

bool TableReader::NextLine(std::string_view* line) {
  while (true) {
    const char* b = buf_.data() + begin_;
    const char* nl = end_ > begin_ ? static_cast<const char*>(std::memchr(b, '\n', end_ - begin_)) : nullptr;
    if (nl != nullptr) {
      std::size_t len = static_cast<std::size_t>(nl - b);
      if (len > 0 && b[len - 1] == '\r') --len;
      *line = std::string_view(b, len);
      begin_ = static_cast<std::size_t>(nl - buf_.data()) + 1;
      ++line_;
      return true;
    }
    if (end_ - begin_ > kMaxLineBytes)
      throw Error(file_, line_ + 1, 0,
                  fmt::format("a line longer than {} MiB, the most strapcal reads as one line; a recording's lines are "
                              "a few dozen bytes: is this a binary file or a device?",
                              kMaxLineBytes >> 20));
    if (!Fill()) {
      if (begin_ == end_) return false;
      std::size_t len = end_ - begin_;
      const char* b2 = buf_.data() + begin_;
      if (b2[len - 1] == '\r') --len;
      *line = std::string_view(b2, len);
      begin_ = end_;
      ++line_;
      return true;
    }
  }
}

std::string TableReader::Describe(std::size_t field) const {
  const std::string& d = field < describe_.size() ? describe_[field] : std::string();
  return d.empty() ? fmt::format("column {}", field + 1) : fmt::format("column {} {}", field + 1, d);
}

void TableReader::NotANumber(long line_no, std::size_t field, const char* start, const char* p,
                             const char* end) const {
  const char d = DelimChar(delim_);
  const char* q = p;
  while (q < end && *q != d && *q != ' ' && *q != '\t') ++q;
  const long col = static_cast<long>(p - start) + 1;
  if (q == p)
    throw Error(file_, line_no, col, fmt::format("{}: expected a number, found an empty field", Describe(field)));
  throw Error(file_, line_no, col,
              fmt::format("{}: expected a number, found \"{}\"", Describe(field),
                          Printable(std::string_view(p, static_cast<std::size_t>(q - p)))));
}

void TableReader::Parse(std::string_view line, long line_no, double* const out) const {
  const char* const start = line.data();
  const char* p = start;
  const char* const end = start + line.size();
  const bool ws = delim_ == Delimiter::kWhitespace;
  const char d = DelimChar(delim_);
  const int* const slots = slot_.data();
  const std::size_t nf = fields_;
  auto col = [&](const char* q) { return static_cast<long>(q - start) + 1; };
  std::size_t f = 0;
  // slots[nf] is -2: a field past the last is "too many" (checked off the hot path).
  while (true) {
    while (p < end && (*p == ' ' || *p == '\t') && !(d == '\t' && *p == '\t')) ++p;
    if (ws && p == end) break;
    const char* const field = p;
    const char* after_number = nullptr;
    const int slot = slots[f];
    if (slot >= 0) {
      double v;
      const char* e = ParseNumber(p, end, &v);
      if (e == nullptr) NotANumber(line_no, f, start, p, end);
      if (!std::isfinite(v))
        throw Error(file_, line_no, col(p),
                    fmt::format("{}: expected a finite number, found \"{}\"", Describe(f),
                                Printable(std::string_view(p, static_cast<std::size_t>(e - p)))));
      out[slot] = v;
      p = after_number = e;
    } else if (slot == -2) {
      throw Error(file_, line_no, col(p), fmt::format("expected {} fields, found more", nf));
    } else if (!ws && p < end && *p == '"') {  // a quoted text field, never parsed
      ++p;
      while (p < end && !(*p == '"' && (p + 1 >= end || p[1] != '"'))) p += *p == '"' ? 2 : 1;
      if (p < end) ++p;
    } else {  // a text field, never parsed
      while (p < end && *p != d && !(ws && *p == '\t')) ++p;
    }
    ++f;
    if (ws) {
      if (p < end && *p != ' ' && *p != '\t') {
        if (p == after_number) NotANumber(line_no, f - 1, start, field, end);  // "12abc"
        throw Error(file_, line_no, col(p),
                    fmt::format("after {}: expected whitespace between fields, found \"{}\"{}", Describe(f - 1),
                                Printable(std::string_view(p, 1)),
                                *p == ',' ? " (comma-separated data: use --delimiter comma or --format csv)" : ""));
      }
      continue;
    }
    while (p < end && (*p == ' ' || (*p == '\t' && d != '\t'))) ++p;
    if (p == end) break;
    if (*p != d) {
      if (p == after_number) NotANumber(line_no, f - 1, start, field, end);  // "12abc"
      throw Error(file_, line_no, col(p),
                  fmt::format("after {}: expected \"{}\" or the end of the line, found \"{}\"", Describe(f - 1),
                              ToString(delim_), Printable(std::string_view(p, 1))));
    }
    ++p;
  }
  if (f != nf) throw Error(file_, line_no, col(end), fmt::format("expected {} fields, found {}", nf, f));
}

void TableReader::SetThreads(unsigned n) {
  threads_ = n == 0 ? ThreadCount(0, 8, 8) : n;
}

namespace {

// The same error with its line number moved by `offset` lines.
Error Relocated(const Error& e, long offset) {
  // what() is "file:line[:column]: message"; keep the message.
  std::size_t prefix = e.file().size();
  if (e.line() > 0) prefix += 1 + std::to_string(e.line()).size();
  if (e.column() > 0) prefix += 1 + std::to_string(e.column()).size();
  if (prefix > 0) prefix += 2;
  return Error(e.file(), e.line() + offset, e.column(), std::string(e.what() + prefix));
}

}  // namespace

void TableReader::ParsePiece(Piece* pc) const {
  pc->lines.clear();
  pc->failure.reset();
  pc->resume = nullptr;
  pc->lines_used = 0;
  // A row is parsed into `row` (in L1), then only its mapped slots are kept:
  // the piece's rows stay small enough for the cache between parsing and serving.
  std::vector<int> used;  // the slot of each parsed field, in field order (NextValues reads them back so)
  for (int sl : slot_)
    if (sl >= 0) used.push_back(sl);
  const std::size_t ns = used.size();
  std::vector<double> row(slots_, kNaN);
  const bool plain_comments = comment_ == "#%";
  long local = 0;
  const char* p = pc->begin;
  const char* const e = pc->end;
  // Room for the rows of lines of 64 bytes or more, doubled when they are shorter (resizing touches the memory).
  std::size_t rows = 0, room = std::max<std::size_t>(static_cast<std::size_t>(e - p) / 64 + 16,
                                                     ns > 0 ? pc->values.size() / ns : 0);
  if (pc->values.size() < room * ns) pc->values.resize(room * ns);
  pc->lines.reserve(room);
  while (p < e) {
    const char* nl = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(e - p)));
    const char* le = nl != nullptr ? nl : e;
    ++local;
    const char* const b = p;
    p = nl != nullptr ? nl + 1 : e;
    if (le > b && le[-1] == '\r') --le;
    const char* q = b;
    while (q < le && (*q == ' ' || *q == '\t')) ++q;
    if (q == le) continue;
    if (plain_comments ? (*q == '#' || *q == '%') : comment_.find(*q) != std::string::npos) continue;
    if (rows == room) pc->values.resize((room *= 2) * ns);
    try {
      Parse(std::string_view(b, static_cast<std::size_t>(le - b)), local, row.data());
    } catch (const Error& err) {
      pc->failure.emplace(err);
      pc->resume = p;
      pc->lines_used = local;
      return;
    }
    double* const out = pc->values.data() + rows * ns;
    for (std::size_t i = 0; i < ns; ++i) out[i] = row[static_cast<std::size_t>(used[i])];
    pc->lines.push_back(local);
    ++rows;
  }
  pc->lines_used = local;
}

// Splits the buffer's whole lines into pieces and parses them (in parallel when
// there is enough text). False at the end of the file.
bool TableReader::FillPieces() {
  piece_ = 0;
  row_ = 0;
  while (true) {
    const char* b = buf_.data() + begin_;
    const std::size_t n = end_ - begin_;
    const void* last = n > 0 ? memrchr(b, '\n', n) : nullptr;
    std::size_t take = last != nullptr ? static_cast<std::size_t>(static_cast<const char*>(last) - b) + 1
                       : eof_      ? n
                                   : 0;
    if (take == 0 && !eof_) {
      if (n > kMaxLineBytes)
        throw Error(file_, base_ + 1, 0,
                    fmt::format("a line longer than {} MiB, the most strapcal reads as one line; a recording's lines "
                                "are a few dozen bytes: is this a binary file or a device?",
                                kMaxLineBytes >> 20));
      if (!Fill() && begin_ == end_) return false;
      continue;
    }
    if (take == 0) return false;
    // Pieces of at least 256 KiB, one per thread, cut after a newline.
    constexpr std::size_t kMinPiece = 256 << 10;
    const std::size_t k = std::max<std::size_t>(1, std::min<std::size_t>(threads_, take / kMinPiece));
    pieces_.resize(k);
    const char* const e = b + take;
    const char* from = b;
    for (std::size_t i = 0; i < k; ++i) {
      const char* to = e;
      if (i + 1 < k) {
        const char* target = b + take * (i + 1) / k;
        if (target < from) target = from;
        const void* nl = std::memchr(target, '\n', static_cast<std::size_t>(e - target));
        to = nl != nullptr ? static_cast<const char*>(nl) + 1 : e;
      }
      pieces_[i].begin = from;
      pieces_[i].end = to;
      from = to;
    }
    ParallelFor(k, static_cast<unsigned>(k), [this](std::size_t i) { ParsePiece(&pieces_[i]); });
    begin_ += take;
    return true;
  }
}

bool TableReader::Next(TableRow* row) {
  if (row->values.size() != slots_) row->values.assign(slots_, kNaN);
  const double* v = nullptr;
  if (!NextValues(&v, &row->line)) return false;
  double* out = row->values.data();
  for (std::size_t i = 0; i < slots_; ++i) out[i] = v[i];
  return true;
}

bool TableReader::NextValues(const double** values, long* line_no) {
  if (next_pending_ < pending_.size()) {
    const auto& [text, line] = pending_[next_pending_++];
    *line_no = line;
    pending_row_.assign(slots_, kNaN);
    Parse(text, line, pending_row_.data());
    *values = pending_row_.data();
    return true;
  }
  while (true) {
    if (piece_ < pieces_.size()) {
      Piece& pc = pieces_[piece_];
      if (row_ < pc.lines.size()) {
        *line_no = line_ = base_ + pc.lines[row_];
        // Back to slots: the mapped ones from the piece, NaN in the others.
        if (pending_row_.size() != slots_) pending_row_.assign(slots_, kNaN);
        std::size_t parsed = 0;
        for (const int sl : slot_) parsed += sl >= 0;
        const double* v = pc.values.data() + row_ * parsed;
        double* out = pending_row_.data();
        for (const int sl : slot_)
          if (sl >= 0) out[sl] = *v++;
        *values = out;
        ++row_;
        return true;
      }
      if (pc.failure) {
        // The rows before it are served; the lines after it are parsed when asked for (--skip-bad-lines).
        Error err = Relocated(*pc.failure, base_);
        *line_no = line_ = err.line();
        base_ += pc.lines_used;
        pc.begin = pc.resume;
        ParsePiece(&pc);
        row_ = 0;
        throw err;
      }
      base_ += pc.lines_used;
      ++piece_;
      row_ = 0;
      continue;
    }
    if (!FillPieces()) {
      pieces_.clear();
      line_ = base_;
      return false;
    }
  }
}

bool TableReader::ParsedRows(const double** values, std::size_t* count, std::size_t* stride) const {
  if (next_pending_ < pending_.size() || piece_ >= pieces_.size()) return false;
  const Piece& pc = pieces_[piece_];
  if (row_ >= pc.lines.size()) return false;
  std::size_t parsed = 0;
  for (const int sl : slot_) parsed += sl >= 0;
  *stride = parsed;
  *count = pc.lines.size() - row_;
  *values = pc.values.data() + row_ * parsed;
  return true;
}

void TableReader::TakeRows(std::size_t k) {
  if (k == 0) return;
  row_ += k;
  line_ = base_ + pieces_[piece_].lines[row_ - 1];
}

int TableReader::ParsedIndex(std::size_t slot) const {
  int index = 0;
  for (const int sl : slot_) {
    if (sl == static_cast<int>(slot)) return index;
    index += sl >= 0;
  }
  return -1;
}

// ------------------------------------------------------------ RecordingReader

RecordingReader::RecordingReader(const std::vector<std::string>& files, const ReaderOptions& options)
    : files_(files), o_(options), format_(options.format) {
  Init(files.size());
  const Delimiter d = format_ == RecordingFormat::kImuTk && o_.delimiter == Delimiter::kAuto ? Delimiter::kWhitespace
                                                                                             : o_.delimiter;
  a_ = std::make_unique<TableReader>(files[0], d, o_.header, o_.comment_chars, o_.chunk_bytes);
  if (format_ == RecordingFormat::kImuTk)
    b_ = std::make_unique<TableReader>(files[1], d, o_.header, o_.comment_chars, o_.chunk_bytes);
  a_->SetThreads(o_.threads);
  if (b_) b_->SetThreads(o_.threads);
  MapTableColumns();
}

RecordingReader::RecordingReader(const std::vector<InMemoryFile>& files, const ReaderOptions& options)
    : o_(options), format_(options.format) {
  for (const auto& f : files) files_.push_back(f.name);
  Init(files.size());
  const Delimiter d = format_ == RecordingFormat::kImuTk && o_.delimiter == Delimiter::kAuto ? Delimiter::kWhitespace
                                                                                             : o_.delimiter;
  a_ = std::make_unique<TableReader>(files[0], d, o_.header, o_.comment_chars);
  if (format_ == RecordingFormat::kImuTk) b_ = std::make_unique<TableReader>(files[1], d, o_.header, o_.comment_chars);
  a_->SetThreads(o_.threads);
  if (b_) b_->SetThreads(o_.threads);
  MapTableColumns();
}

void RecordingReader::Init(std::size_t n_files) {
  if (const std::string e = o_.Validate(); !e.empty()) throw UsageError(e);
  if (n_files == 0) throw UsageError("no recording file given");
  if (format_ == RecordingFormat::kAuto) format_ = n_files == 2 ? RecordingFormat::kImuTk : RecordingFormat::kTable;
  if (format_ == RecordingFormat::kTable && n_files != 1)
    throw UsageError(fmt::format("format csv reads one file; {} were given (two files: --format imu_tk, "
                                 "accelerometer file first)", n_files));
  if (format_ == RecordingFormat::kImuTk && n_files != 2)
    throw UsageError(fmt::format("format imu_tk reads two files, the accelerometer file then the gyro file; {} given",
                                 n_files));
  if (format_ == RecordingFormat::kImuTk && !o_.HasTimeColumn())
    throw UsageError("the imu_tk format has a time column in each file: drop --rate, or give --time-unit samples if it "
                     "counts samples");
  if (format_ == RecordingFormat::kImuTk)
    for (const std::string& c : o_.columns)
      if (!c.empty()) throw UsageError("the imu_tk format has the fixed columns t x y z; --columns applies to csv");
  time_factor_ = o_.time_unit == TimeUnit::kSamples ? 1.0 / o_.rate_hz : SecondsPer(o_.time_unit);
  gyro_factor_ = o_.gyro_scale * SiPer(o_.gyro_unit);
  accel_factor_ = o_.accel_scale * SiPer(o_.accel_unit);
}

void RecordingReader::MapTableColumns() {
  const std::string time_desc = fmt::format("(t, {})", ToString(o_.time_unit));
  if (format_ == RecordingFormat::kImuTk) {
    for (TableReader* r : {a_.get(), b_.get()}) {
      const Delimiter d = r->delimiter();
      if (r->fields() != 4) {
        const std::string& l = r->first_data();
        throw Error(r->file(), r->first_data_line(), 0,
                    fmt::format("expected 4 {}fields per line (t x y z) in the imu_tk format, found {} in \"{}\"{}",
                                d == Delimiter::kWhitespace ? "whitespace-separated " : "", r->fields(),
                                Printable(l, 60),
                                l.find(',') != std::string::npos && d == Delimiter::kWhitespace
                                    ? " (comma-separated data: use --delimiter comma)" : ""));
      }
      const bool acc = r == a_.get();
      const std::string unit = ToString(acc ? o_.accel_unit : o_.gyro_unit);
      std::vector<std::string> desc = {time_desc};
      for (const char* axis : {"x", "y", "z"}) desc.push_back(fmt::format("({}{}, {})", acc ? "a" : "g", axis, unit));
      r->Select({0, 1, 2, 3}, desc, 4);
    }
    for (std::size_t c = 0; c < 7; ++c) col_[c] = static_cast<int>(c < 4 ? c : c - 3);
    return;
  }
  const std::string& file = a_->file();
  const auto& h = a_->header();
  if (!h.empty() && a_->first_data_line() > 0 && h.size() != a_->fields())
    throw Error(file, a_->first_data_line(), 0,
                fmt::format("the header has {} names but the first data line has {} field{}", h.size(), a_->fields(),
                            a_->fields() == 1 ? "" : "s"));
  const bool timed = o_.HasTimeColumn();
  std::vector<int> slot_of_field(a_->fields(), -1);
  std::vector<std::string> desc(a_->fields());
  for (std::size_t c = 0; c < 7; ++c) {
    col_[c] = -1;
    if (c == 0 && !timed) continue;
    const std::string& spec = o_.columns[c];
    int idx = -1;
    if (!spec.empty() && std::all_of(spec.begin(), spec.end(), [](char ch) { return std::isdigit(static_cast<unsigned char>(ch)); })) {
      idx = spec.size() > 6 ? -1 : std::stoi(spec) - 1;
      if (idx < 0 || static_cast<std::size_t>(idx) >= a_->fields())
        throw Error(file, 1, 0, fmt::format("column map {}={}: the file has {} fields", kChannelNames[c], spec, a_->fields()));
    } else if (!spec.empty()) {
      for (std::size_t k = 0; k < h.size(); ++k)
        if (Lower(h[k]) == Lower(spec)) idx = static_cast<int>(k);
      if (idx < 0)
        throw Error(file, a_->header_line() > 0 ? a_->header_line() : 1, 0,
                    h.empty() ? fmt::format("column map {}={}: the file has no header to find \"{}\" in; give the "
                                            "column's 1-based index", kChannelNames[c], spec, spec)
                              : fmt::format("expected a column \"{}\"{} in the header, found {}; map it with "
                                            "--columns {}=NAME", Printable(spec, 40),
                                            Lower(spec) == kChannelNames[c] ? "" : fmt::format(" ({})", kChannelNames[c]),
                                            Quoted(h), kChannelNames[c]));
    } else if (!h.empty()) {
      for (std::size_t k = 0; k < h.size() && idx < 0; ++k)
        for (const std::string& alias : kAliases[c])
          if (Lower(h[k]) == alias) idx = static_cast<int>(k);
      if (idx < 0 && o_.required[c])
        throw Error(file, a_->header_line(), 0,
                    fmt::format("expected a column \"{}\" in the header, found {}; map it with --columns {}=NAME{}",
                                kChannelNames[c], Quoted(h),
                                kChannelNames[c],
                                c != 0 ? ""
                                : o_.time_unit == TimeUnit::kSamples
                                    ? " (the sample counter that --time-unit samples reads), or drop --time-unit "
                                      "samples: --rate alone numbers the rows"
                                    : ", or give --rate HZ for a recording without time"));
    } else {
      idx = static_cast<int>(timed ? c : c - 1);
      if (static_cast<std::size_t>(idx) >= a_->fields()) {
        if (o_.required[c])
          throw Error(file, a_->first_data_line(), 0,
                      fmt::format("expected at least {} fields ({}gx gy gz ax ay az) without a header, found {}",
                                  timed ? 7 : 6, timed ? "t " : "", a_->fields()));
        idx = -1;
      }
    }
    if (idx < 0) continue;
    for (std::size_t other = 0; other < c; ++other)
      if (col_[other] == idx)
        throw UsageError(fmt::format("column map: {} and {} both read column {}", kChannelNames[other],
                                     kChannelNames[c], idx + 1));
    col_[c] = idx;
    slot_of_field[static_cast<std::size_t>(idx)] = static_cast<int>(c);
    const std::string unit = c == 0 ? ToString(o_.time_unit) : ToString(c <= 3 ? o_.gyro_unit : o_.accel_unit);
    desc[static_cast<std::size_t>(idx)] =
        !h.empty() && Lower(h[static_cast<std::size_t>(idx)]) != kChannelNames[c]
            ? fmt::format("\"{}\" ({}, {})", Printable(h[static_cast<std::size_t>(idx)]), kChannelNames[c], unit)
            : fmt::format("\"{}\" ({})", kChannelNames[c], unit);
  }
  a_->Select(std::move(slot_of_field), std::move(desc), 7);
  if (a_->first_data_line() == 0) throw Error(file, a_->header_line() + 1, 0, "no data lines after the header");
}

RecordingReader::~RecordingReader() = default;

std::size_t RecordingReader::first_line_length() const { return std::max<std::size_t>(a_->first_data().size(), 8); }

std::uint64_t RecordingReader::bytes_read() const { return a_->bytes_read() + (b_ ? b_->bytes_read() : 0); }

std::string RecordingReader::describe_columns() const {
  if (!a_->header().empty())
    return fmt::format("the header names {}", Printable(fmt::format("{}", fmt::join(a_->header(), ", ")), 200));
  return fmt::format("{} field{} per line, no header", a_->fields(), a_->fields() == 1 ? "" : "s");
}

std::string RecordingReader::source() const {
  return files_.size() == 2 ? files_[0] + " + " + files_[1] : files_[0];
}

void RecordingReader::Skip(const std::string& message) {
  ++report_.skipped;
  if (report_.first_skipped.size() < 5) report_.first_skipped.push_back(message);
}

std::string RecordingReader::SortAdvice(const TableReader& r, int time_field) const {
  return SortCommand(r.file(), r.delimiter(), time_field + 1, r.header_line());
}

// False (after skipping, or throws) when t does not follow the previous sample.
bool RecordingReader::CheckTime(double t, const TableReader& r, long line) {
  if (!have_last_ || t > last_t_) return true;
  const int field = &r == a_.get() ? std::max(col_[0], 0) : 0;
  std::string msg;
  if (t == last_t_)
    msg = fmt::format("time {} s repeats the previous sample's: remove the duplicated row (--skip-bad-lines skips it)", t);
  else
    msg = fmt::format("time {} s is before the previous sample's ({} s): the rows are out of time order; sort them by "
                      "time first, e.g. {}{} (--skip-bad-lines skips such rows instead)",
                      t, last_t_, SortAdvice(r, field),
                      o_.time_unit == TimeUnit::kSamples ? "; a sample counter that wraps around must be unwrapped" : "");
  Error e(r.file(), line, field + 1, msg);
  if (!o_.skip_bad_lines) throw e;
  Skip(e.what());
  return false;
}

bool RecordingReader::NextTable(Sample* s) {
  const double* v = nullptr;
  long line = 0;
  while (true) {
    try {
      if (!a_->NextValues(&v, &line)) return false;
    } catch (const Error& e) {
      if (!o_.skip_bad_lines) throw;
      ++rows_;
      Skip(e.what());
      continue;
    }
    row_.line = line;  // the plausibility check names it
    const std::size_t index = rows_++;
    const double t = col_[0] >= 0 ? v[0] * time_factor_ : static_cast<double>(index) / o_.rate_hz;
    if (have_last_ && !(t > last_t_) && !CheckTime(t, *a_, line)) continue;
    last_t_ = t;
    have_last_ = true;
    s->t = t;
    s->gyro = Eigen::Vector3d(v[1], v[2], v[3]) * gyro_factor_;
    s->accel = Eigen::Vector3d(v[4], v[5], v[6]) * accel_factor_;
    return true;
  }
}

bool RecordingReader::ReadTriad(TableReader& r, double* t, Eigen::Vector3d* v) {
  const double* x = nullptr;
  long line = 0;
  while (true) {
    try {
      if (!r.NextValues(&x, &line)) return false;
    } catch (const Error& e) {
      if (!o_.skip_bad_lines) throw;
      Skip(e.what());
      continue;
    }
    *t = x[0] * time_factor_;
    *v = Eigen::Vector3d(x[1], x[2], x[3]);
    return true;
  }
}

bool RecordingReader::NextImuTk(Sample* s) {
  // Pull one accel and one gyro sample; join on equal timestamps.
  double ta = 0, tb = 0;
  Eigen::Vector3d va, vb;
  bool ha = ReadTriad(*a_, &ta, &va);
  bool hb = ReadTriad(*b_, &tb, &vb);
  while (true) {
    if (!ha && !hb) return false;
    if (ha != hb) {
      TableReader& shorter = ha ? *b_ : *a_;
      TableReader& longer = ha ? *a_ : *b_;
      const double tl = ha ? ta : tb;
      throw Error(shorter.file(), shorter.lines(), 0,
                  fmt::format("the {} file ends here (last sample at {} s) but the {} file continues ({}:{}, t = {} s); "
                              "the two imu_tk files must hold the same timestamps",
                              ha ? "gyro" : "accelerometer", have_last_ ? last_t_ : 0.0, ha ? "accelerometer" : "gyro",
                              longer.file(), longer.lines(), tl));
    }
    const double tol = 1e-9 * std::max(std::abs(ta), std::abs(tb)) + 1e-12;
    if (std::abs(ta - tb) > tol) {
      Error e(tb < ta ? b_->file() : a_->file(), tb < ta ? b_->lines() : a_->lines(), 1,
              fmt::format("timestamp {} s has no match in the {} file (which is at {} s, {}:{}); the two imu_tk files "
                          "must hold the same timestamps",
                          std::min(ta, tb), tb < ta ? "accelerometer" : "gyro", std::max(ta, tb),
                          tb < ta ? a_->file() : b_->file(), tb < ta ? a_->lines() : b_->lines()));
      if (!o_.skip_bad_lines) throw e;
      Skip(e.what());
      if (tb < ta) hb = ReadTriad(*b_, &tb, &vb);
      else ha = ReadTriad(*a_, &ta, &va);
      continue;
    }
    if (have_last_ && !(ta > last_t_) && !CheckTime(ta, *a_, a_->lines())) {
      ha = ReadTriad(*a_, &ta, &va);
      hb = ReadTriad(*b_, &tb, &vb);
      continue;
    }
    last_t_ = ta;
    have_last_ = true;
    s->t = ta;
    s->accel = va * accel_factor_;
    s->gyro = vb * gyro_factor_;
    return true;
  }
}

// Values and times no sensor gives (docs/reader.md, "Plausibility"): checked
// on each sample as it is read, and at the end of the file.
struct RecordingReader::Plausibility {
  double intervals[15] = {};
  int n = 0;
  double typical = 0;     // median of the first intervals (s)
  double prev_t = 0;      // the last accepted sample's time
  bool have_prev = false, nonzero = false;

  // False (after Skip) for a sample skip_bad_lines drops; throws otherwise.
  bool Accept(RecordingReader& r, const Sample& s) {
    const bool tk = r.format_ == RecordingFormat::kImuTk;
    const TableReader& f = *r.a_;
    const long line = tk ? f.lines() : r.row_.line;
    auto fail = [&](int column, const std::string& msg, bool skippable) {
      Error e(f.file(), line, column, msg);
      if (!skippable || !r.o_.skip_bad_lines) throw e;
      r.Skip(e.what());
      r.last_t_ = prev_t;
      r.have_last_ = have_prev;
      return false;
    };
    if (!(std::abs(s.t) <= kMaxPlausibleTimeS))
      return fail(tk ? 1 : r.col_[0] + 1,
                  fmt::format("time {:g} s is beyond {:g} s ({:.0f} years): a time in ms, us or ns read as s (give "
                              "--time-unit), or a corrupt field", s.t, kMaxPlausibleTimeS, kMaxPlausibleTimeS / 3.156e7),
                  true);
    for (std::size_t c = 1; c < 7; ++c) {
      const double v = c <= 3 ? s.gyro(static_cast<int>(c - 1)) : s.accel(static_cast<int>(c - 4));
      if (std::abs(v) > kMaxPlausibleValue)
        return fail(tk ? static_cast<int>(c <= 3 ? c + 1 : c - 2) : r.col_[c] + 1,
                    fmt::format("{} = {:g} ({}) is beyond {:g} in magnitude: no sensor outputs that (an overflowed or "
                                "corrupt field, or a wrong --{}-scale)",
                                kChannelNames[c], v, ToString(c <= 3 ? r.o_.gyro_unit : r.o_.accel_unit),
                                kMaxPlausibleValue, c <= 3 ? "gyro" : "accel"),
                    true);
      nonzero = nonzero || (v != 0 && !std::isnan(v));
    }
    if (have_prev) {
      const double dt = s.t - prev_t;
      if (n >= 3 && dt > kMaxGapIntervals * typical)
        fail(tk ? 1 : r.col_[0] + 1,
             fmt::format("time jumps from {:g} s to {:g} s, {:.3g} times the typical sample interval ({:g} s; more than "
                         "{:g}): a clock reset, a lost stretch of data or a corrupt time; split the recording here, or "
                         "correct the time",
                         prev_t, s.t, dt / typical, typical, kMaxGapIntervals),
             false);
      if (n < 15) {
        intervals[n++] = dt;
        double sorted[15];
        std::copy(intervals, intervals + n, sorted);
        std::nth_element(sorted, sorted + n / 2, sorted + n);
        typical = sorted[n / 2];
      }
    }
    prev_t = s.t;
    have_prev = true;
    return true;
  }

  void AtEnd(const RecordingReader& r) const {
    if (r.report_.samples > 0 && !nonzero)
      throw Error(fmt::format("{}: every gyro and accelerometer value of its {} samples is 0: no sensor at rest on "
                              "Earth reads that (gravity); a dead or unconnected IMU, or the wrong columns (--columns)",
                              r.source(), r.report_.samples));
  }
};

bool RecordingReader::Next(Sample* s) {
  if (!plausible_) plausible_ = std::make_unique<Plausibility>();
  bool ok = format_ == RecordingFormat::kImuTk ? NextImuTk(s) : NextTable(s);
  while (ok && !plausible_->Accept(*this, *s)) ok = format_ == RecordingFormat::kImuTk ? NextImuTk(s) : NextTable(s);
  if (!ok) plausible_->AtEnd(*this);
  if (ok) ++report_.samples;
  report_.lines = static_cast<std::size_t>(a_->lines() + (b_ ? b_->lines() : 0));
  return ok;
}

// Rows already parsed, taken while each passes every check the careful path
// (Next) makes: time after the previous sample's, plausible values, no gap
// (docs/reader.md, "Plausibility"). The first row that fails one is left to
// Next, which gives its message or skips it exactly as for any other row.
// Only once the typical interval is known (15 intervals) and for columns
// whose unmapped channels read NaN, as in NextTable.
namespace {

// Where Read puts samples: Grow(k) makes room for k more, Put(i, ...) writes
// the i-th of them, Keep(i) keeps the first i; Append adds one.
struct VectorSink {
  std::vector<double>* t;
  std::vector<Eigen::Vector3d>*gyro, *accel;
  std::size_t n0 = 0;
  void Grow(std::size_t k) {
    n0 = t->size();
    t->resize(n0 + k);
    gyro->resize(n0 + k);
    accel->resize(n0 + k);
  }
  void Put(std::size_t i, double ti, const Eigen::Vector3d& g, const Eigen::Vector3d& f) {
    (*t)[n0 + i] = ti;
    (*gyro)[n0 + i] = g;
    (*accel)[n0 + i] = f;
  }
  void Keep(std::size_t i) {
    t->resize(n0 + i);
    gyro->resize(n0 + i);
    accel->resize(n0 + i);
  }
  void Append(const Sample& s) {
    t->push_back(s.t);
    gyro->push_back(s.gyro);
    accel->push_back(s.accel);
  }
};

struct ColumnSink {
  std::array<std::vector<double>*, 7> col;
  std::array<double*, 7> at{};
  void Grow(std::size_t k) {
    for (std::size_t c = 0; c < 7; ++c)
      if (col[c] != nullptr) {
        const std::size_t n0 = col[c]->size();
        col[c]->resize(n0 + k);
        at[c] = col[c]->data() + n0;
      }
  }
  void Put(std::size_t i, double ti, const Eigen::Vector3d& g, const Eigen::Vector3d& f) {
    if (at[0] != nullptr) at[0][i] = ti;
    for (int c = 0; c < 3; ++c) {
      if (at[1 + c] != nullptr) at[1 + c][i] = g(c);
      if (at[4 + c] != nullptr) at[4 + c][i] = f(c);
    }
  }
  void Keep(std::size_t i) {
    for (std::size_t c = 0; c < 7; ++c)
      if (col[c] != nullptr) col[c]->resize(static_cast<std::size_t>(at[c] - col[c]->data()) + i);
  }
  void Append(const Sample& s) {
    if (col[0] != nullptr) col[0]->push_back(s.t);
    for (int c = 0; c < 3; ++c) {
      if (col[1 + c] != nullptr) col[1 + c]->push_back(s.gyro(c));
      if (col[4 + c] != nullptr) col[4 + c]->push_back(s.accel(c));
    }
  }
};

}  // namespace

template <class Sink>
std::size_t RecordingReader::ReadParsed(Sink& sink, std::size_t max) {
  Plausibility& pl = *plausible_;
  if (!(pl.n >= 15 && pl.have_prev && have_last_)) return 0;
  const bool tk = format_ == RecordingFormat::kImuTk;
  const double *va = nullptr, *vb = nullptr;
  std::size_t na = 0, nb = 0, sa = 0, sb = 0;
  if (!a_->ParsedRows(&va, &na, &sa)) return 0;
  if (tk && !b_->ParsedRows(&vb, &nb, &sb)) return 0;
  const std::size_t k = std::min(max, tk ? std::min(na, nb) : na);
  // Where each channel is in a row: [0] t, [1..3] gyro, [4..6] accel; -1 = NaN.
  int at[7];
  for (std::size_t c = 0; c < 7; ++c) {
    if (tk) at[c] = c == 0 ? 0 : static_cast<int>(c <= 3 ? c : c - 3);
    else at[c] = a_->ParsedIndex(c);
  }
  if (!tk && col_[0] < 0) at[0] = -1;
  const double gap = kMaxGapIntervals * pl.typical;
  double last = last_t_;
  bool nonzero = pl.nonzero;
  sink.Grow(k);
  std::size_t i = 0;
  for (; i < k; ++i) {
    const double* xa = va + i * sa;
    double v[7];
    double t;
    if (tk) {
      const double* xb = vb + i * sb;
      const double ta = xa[0] * time_factor_, tb = xb[0] * time_factor_;
      const double tol = 1e-9 * std::max(std::abs(ta), std::abs(tb)) + 1e-12;
      if (std::abs(ta - tb) > tol) break;
      t = ta;
      for (int c = 1; c <= 3; ++c) v[c] = xb[c];
      for (int c = 4; c <= 6; ++c) v[c] = xa[c - 3];
    } else {
      t = at[0] >= 0 ? xa[at[0]] * time_factor_ : static_cast<double>(rows_ + i) / o_.rate_hz;
      for (int c = 1; c < 7; ++c) v[c] = at[c] >= 0 ? xa[at[c]] : kNaN;
    }
    if (!(t > last) || !(std::abs(t) <= kMaxPlausibleTimeS)) break;
    const Eigen::Vector3d g = Eigen::Vector3d(v[1], v[2], v[3]) * gyro_factor_;
    const Eigen::Vector3d f = Eigen::Vector3d(v[4], v[5], v[6]) * accel_factor_;
    bool ok = true;
    for (int c = 0; c < 3; ++c) ok = ok && !(std::abs(g(c)) > kMaxPlausibleValue) && !(std::abs(f(c)) > kMaxPlausibleValue);
    if (!ok || t - last > gap) break;
    for (int c = 0; c < 3; ++c) {
      nonzero = nonzero || (g(c) != 0 && !std::isnan(g(c)));
      nonzero = nonzero || (f(c) != 0 && !std::isnan(f(c)));
    }
    sink.Put(i, t, g, f);
    last = t;
  }
  sink.Keep(i);
  a_->TakeRows(i);
  if (tk) b_->TakeRows(i);
  if (i > 0) {
    if (!tk) rows_ += i;
    last_t_ = pl.prev_t = last;
    pl.nonzero = nonzero;
    report_.samples += i;
  }
  return i;
}

template <class Sink>
std::size_t RecordingReader::ReadInto(Sink& sink, std::size_t max) {
  std::size_t done = 0;
  Sample s;
  while (done < max) {
    if (plausible_) {
      if (const std::size_t k = ReadParsed(sink, max - done); k > 0) {
        done += k;
        continue;
      }
    }
    if (!Next(&s)) break;
    sink.Append(s);
    ++done;
  }
  report_.lines = static_cast<std::size_t>(a_->lines() + (b_ ? b_->lines() : 0));
  return done;
}

std::size_t RecordingReader::Read(std::vector<double>* t, std::vector<Eigen::Vector3d>* gyro,
                                  std::vector<Eigen::Vector3d>* accel, std::size_t max) {
  VectorSink sink{t, gyro, accel};
  return ReadInto(sink, max);
}

std::size_t RecordingReader::Read(const std::array<std::vector<double>*, 7>& columns, std::size_t max) {
  ColumnSink sink{columns};
  return ReadInto(sink, max);
}

namespace {

Error NoSamples(const RecordingReader& r) {
  const ReadReport& rr = r.report();
  return Error(fmt::format("{}: no valid samples{}", r.source(),
                           rr.skipped ? fmt::format(": all {} data lines were bad (first: {})", rr.skipped,
                                                    rr.first_skipped.front())
                                      : ""));
}

Recording Collect(RecordingReader& r, std::size_t bytes, ReadReport* report) {
  Recording rec;
  rec.source = r.source();
  std::vector<double> t;  // plain vectors while growing, moved into the columns at the end
  std::vector<Eigen::Vector3d> gyro, accel;
  if (bytes > 0) {
    // Lines in the file from the length of its first data line, 5 % spare.
    const std::size_t len = r.first_line_length() + 1;
    const std::size_t guess = static_cast<std::size_t>(1.05 * static_cast<double>(bytes) / static_cast<double>(len)) + 16;
    t.reserve(guess);
    gyro.reserve(guess);
    accel.reserve(guess);
  }
  while (r.Read(&t, &gyro, &accel, std::numeric_limits<std::size_t>::max()) > 0) {
  }
  rec.t = std::move(t);
  rec.gyro = std::move(gyro);
  rec.accel = std::move(accel);
  if (report) *report = r.report();
  if (rec.t.empty()) throw NoSamples(r);
  return rec;
}

}  // namespace

Recording ReadRecording(const std::vector<std::string>& files, const ReaderOptions& options, ReadReport* report) {
  RecordingReader r(files, options);
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(files[0], ec);
  return Collect(r, ec ? 0 : static_cast<std::size_t>(bytes), report);
}

Recording ReadRecording(const std::vector<InMemoryFile>& files, const ReaderOptions& options, ReadReport* report) {
  RecordingReader r(files, options);
  return Collect(r, files.empty() ? 0 : files[0].text.size(), report);
}

bool RecordingSource::Next(SampleBlock* b) {
  if (done_ || rec_.size() == 0) return false;
  done_ = true;
  *b = {rec_.t.data(), rec_.gyro.data(), rec_.accel.data(), rec_.size()};
  return true;
}

struct FileSource::Prefetch {
  struct Block {
    std::vector<double> t;
    std::vector<Eigen::Vector3d> gyro, accel;
    std::size_t n = 0;
  };
  Block blocks[2];
  std::mutex mu;
  std::condition_variable cv;
  bool ready = false, stop = false;  // blocks[ready_block] is filled and not yet taken
  int ready_block = 0, held = -1;    // held: the block the caller works on
  std::exception_ptr error;          // with ready: the read of that block threw
  std::thread worker;

  // Fills the blocks in turn, each once the caller has let go of it.
  void Work(RecordingReader* reader, std::size_t max) {
    for (int w = 0;; w ^= 1) {
      {
        std::unique_lock lk(mu);
        cv.wait(lk, [&] { return stop || held != w; });
        if (stop) return;
      }
      Block& b = blocks[w];
      b.t.clear();
      b.gyro.clear();
      b.accel.clear();
      std::exception_ptr e;
      try {
        b.n = reader->Read(&b.t, &b.gyro, &b.accel, max);
      } catch (...) {
        e = std::current_exception();
        b.n = 0;
      }
      std::unique_lock lk(mu);
      cv.wait(lk, [&] { return stop || !ready; });
      if (stop) return;
      ready = true;
      ready_block = w;
      error = e;
      cv.notify_all();
      if (e || b.n == 0) return;
    }
  }
};

FileSource::FileSource(std::vector<std::string> files, ReaderOptions options, std::size_t block_samples)
    : files_(std::move(files)), options_(std::move(options)), block_(std::max<std::size_t>(block_samples, 1)) {
  reader_ = std::make_unique<RecordingReader>(files_, options_);
  source_ = reader_->source();
}

FileSource::~FileSource() { Stop(); }

void FileSource::Stop() {
  if (!prefetch_) return;
  {
    std::lock_guard lk(prefetch_->mu);
    prefetch_->stop = true;
  }
  prefetch_->cv.notify_all();
  if (prefetch_->worker.joinable()) prefetch_->worker.join();
  prefetch_.reset();
}

void FileSource::Rewind() {
  if (!started_) return;  // the first pass has not begun: the reader is fresh
  Stop();
  if (first_pass_) report_ = reader_->report();  // a first pass given up early: what it saw
  first_pass_ = false;
  reader_ = std::make_unique<RecordingReader>(files_, options_);
  samples_ = 0;
  ended_ = false;
}

bool FileSource::Next(SampleBlock* out) {
  started_ = true;
  if (ended_) return false;
  if (!prefetch_) {
    prefetch_ = std::make_unique<Prefetch>();
    prefetch_->worker = std::thread(&Prefetch::Work, prefetch_.get(), reader_.get(), block_);
  }
  Prefetch& p = *prefetch_;
  int k = 0;
  std::exception_ptr e;
  {
    std::unique_lock lk(p.mu);
    p.held = -1;  // the caller is done with the last block
    p.cv.notify_all();
    p.cv.wait(lk, [&] { return p.ready; });
    k = p.ready_block;
    e = p.error;
    p.ready = false;
    p.held = k;
    p.cv.notify_all();
  }
  const Prefetch::Block& b = p.blocks[k];
  if (e || b.n == 0) {
    Stop();  // the worker has returned
    ended_ = true;
    if (e) std::rethrow_exception(e);
    if (first_pass_) {
      report_ = reader_->report();
      if (samples_ == 0) throw NoSamples(*reader_);
    }
    return false;
  }
  samples_ += b.n;
  *out = {b.t.data(), b.gyro.data(), b.accel.data(), b.n};
  return true;
}

}  // namespace strapcal
