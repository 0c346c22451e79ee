#include "strapcal/reader.hpp"

#include <fast_float/fast_float.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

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

// The field text starting at p, for messages (at most 40 characters).
std::string_view Token(const char* p, const char* end, char delim) {
  const char* q = p;
  while (q < end && *q != delim && *q != ' ' && *q != '\t' && q - p < 40) ++q;
  if (q == p && q < end) ++q;
  return {p, static_cast<std::size_t>(q - p)};
}

// Parses one number at p (a leading '+' is accepted). Returns the end or nullptr.
const char* ParseNumber(const char* p, const char* end, double* v) {
  const char* s = p;
  if (s < end && *s == '+') ++s;
  auto r = fast_float::from_chars(s, end, *v);
  if (r.ec != std::errc()) return nullptr;
  return r.ptr;
}

std::vector<std::string> SplitHeader(std::string_view line, Delimiter d) {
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
      const std::size_t j = line.find(c, i);
      std::string_view f = Trim(line.substr(i, j == std::string_view::npos ? std::string_view::npos : j - i));
      if (f.size() >= 2 && f.front() == '"' && f.back() == '"') f = f.substr(1, f.size() - 2);
      out.emplace_back(f);
      if (j == std::string_view::npos) break;
      i = j + 1;
    }
  }
  return out;
}

// True when every field of the line parses as a number.
bool AllNumeric(std::string_view line, Delimiter d) {
  for (const std::string& f : SplitHeader(line, d)) {
    double v;
    const char* e = ParseNumber(f.data(), f.data() + f.size(), &v);
    if (e == nullptr || e != f.data() + f.size()) return false;
  }
  return true;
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

}  // namespace

const char* ToString(TimeUnit u) {
  switch (u) {
    case TimeUnit::kS: return "s";
    case TimeUnit::kMs: return "ms";
    case TimeUnit::kUs: return "us";
    case TimeUnit::kNs: return "ns";
  }
  return "?";
}
TimeUnit ParseTimeUnit(const std::string& s) {
  if (s == "s") return TimeUnit::kS;
  if (s == "ms") return TimeUnit::kMs;
  if (s == "us" || s == "\xC2\xB5s" || s == "\xCE\xBCs") return TimeUnit::kUs;
  if (s == "ns") return TimeUnit::kNs;
  throw UsageError(fmt::format("unknown time unit \"{}\"; expected s, ms, us or ns", s));
}
double SecondsPer(TimeUnit u) {
  switch (u) {
    case TimeUnit::kS: return 1.0;
    case TimeUnit::kMs: return 1e-3;
    case TimeUnit::kUs: return 1e-6;
    case TimeUnit::kNs: return 1e-9;
  }
  return 1.0;
}

const char* ToString(ValueUnit u) {
  switch (u) {
    case ValueUnit::kCounts: return "counts";
    case ValueUnit::kRadPerS: return "rad/s";
    case ValueUnit::kDegPerS: return "deg/s";
    case ValueUnit::kDegPerH: return "deg/h";
    case ValueUnit::kMPerS2: return "m/s^2";
    case ValueUnit::kG: return "g";
  }
  return "?";
}
ValueUnit ParseValueUnit(const std::string& s) {
  if (s == "counts" || s == "count") return ValueUnit::kCounts;
  if (s == "rad/s") return ValueUnit::kRadPerS;
  if (s == "deg/s") return ValueUnit::kDegPerS;
  if (s == "deg/h") return ValueUnit::kDegPerH;
  if (s == "m/s^2" || s == "m/s2" || s == "mps2") return ValueUnit::kMPerS2;
  if (s == "g") return ValueUnit::kG;
  throw UsageError(fmt::format("unknown unit \"{}\"; expected counts, rad/s, deg/s, deg/h, m/s^2 or g", s));
}
double SiPer(ValueUnit u) {
  switch (u) {
    case ValueUnit::kCounts: return 1.0;
    case ValueUnit::kRadPerS: return 1.0;
    case ValueUnit::kDegPerS: return units::kDeg;
    case ValueUnit::kDegPerH: return units::kDeg / 3600.0;
    case ValueUnit::kMPerS2: return 1.0;
    case ValueUnit::kG: return 9.80665;  // standard gravity, the usual meaning of "g" in datasheets
  }
  return 1.0;
}
bool IsGyroUnit(ValueUnit u) {
  return u == ValueUnit::kCounts || u == ValueUnit::kRadPerS || u == ValueUnit::kDegPerS || u == ValueUnit::kDegPerH;
}
bool IsAccelUnit(ValueUnit u) { return u == ValueUnit::kCounts || u == ValueUnit::kMPerS2 || u == ValueUnit::kG; }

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
    return fmt::format("invalid option: gyro unit = {}; expected counts, rad/s, deg/s or deg/h", ToString(gyro_unit));
  if (!IsAccelUnit(accel_unit))
    return fmt::format("invalid option: accel unit = {}; expected counts, m/s^2 or g", ToString(accel_unit));
  if (!std::isfinite(gyro_scale) || gyro_scale == 0)
    return fmt::format("invalid option: gyro_scale = {} (1); expected finite and non-zero", gyro_scale);
  if (!std::isfinite(accel_scale) || accel_scale == 0)
    return fmt::format("invalid option: accel_scale = {} (1); expected finite and non-zero", accel_scale);
  return {};
}

void ReaderOptions::SetColumns(const std::string& spec) {
  std::size_t i = 0;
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
      columns[static_cast<std::size_t>(it - kChannelNames.begin())] = item.substr(eq + 1);
    }
    i = j + 1;
  }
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
    : file_(file), buf_(std::max<std::size_t>(chunk_bytes, 4096)), delim_(delimiter), comment_(comment_chars) {
  f_ = std::fopen(file.c_str(), "rb");
  if (f_ == nullptr) throw Error(file, 0, 0, fmt::format("cannot open the file: {}", std::strerror(errno)));
  std::string_view line;
  long first_line = 0;
  bool any = false;
  while (NextLine(&line)) {
    any = true;
    const std::string_view t = Trim(line);
    if (t.empty() || comment_.find(t.front()) != std::string::npos) continue;
    first_line = line_;
    break;
  }
  if (first_line == 0) {
    throw Error(file, 0, 0, any ? "no data: the file holds only blank or comment lines"
                                : "empty file; expected lines of numbers (t and 3 or 6 sensor columns)");
  }
  const std::string first(Trim(line));
  if (delim_ == Delimiter::kAuto) {
    if (first.find(',') != std::string::npos) delim_ = Delimiter::kComma;
    else if (first.find(';') != std::string::npos) delim_ = Delimiter::kSemicolon;
    else if (first.find('\t') != std::string::npos && first.find(' ') == std::string::npos) delim_ = Delimiter::kTab;
    else delim_ = Delimiter::kWhitespace;
  }
  const bool is_header = header ? *header : !AllNumeric(first, delim_);
  if (is_header) {
    header_ = SplitHeader(first, delim_);
    fields_ = header_.size();
    // The field count comes from the first data line.
    while (NextLine(&line)) {
      const std::string_view t = Trim(line);
      if (t.empty() || comment_.find(t.front()) != std::string::npos) continue;
      pending_ = std::string(t);
      pending_line_ = line_;
      break;
    }
  } else {
    pending_ = first;
    pending_line_ = first_line;
  }
  if (pending_) {
    first_data_ = *pending_;
    first_data_line_ = pending_line_;
    fields_ = SplitHeader(*pending_, delim_).size();
  }
}

TableReader::~TableReader() {
  if (f_) std::fclose(f_);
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
  return true;
}

bool TableReader::NextLine(std::string_view* line) {
  while (true) {
    const char* b = buf_.data() + begin_;
    const char* nl = static_cast<const char*>(std::memchr(b, '\n', end_ - begin_));
    if (nl != nullptr) {
      std::size_t len = static_cast<std::size_t>(nl - b);
      if (len > 0 && b[len - 1] == '\r') --len;
      *line = std::string_view(b, len);
      begin_ = static_cast<std::size_t>(nl - buf_.data()) + 1;
      ++line_;
      return true;
    }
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

void TableReader::Parse(std::string_view line, TableRow* row) {
  row->values.clear();
  const char* const start = line.data();
  const char* p = start;
  const char* const end = start + line.size();
  const bool ws = delim_ == Delimiter::kWhitespace;
  const char d = DelimChar(delim_);
  auto col = [&](const char* q) { return static_cast<long>(q - start) + 1; };
  while (true) {
    while (p < end && (*p == ' ' || *p == '\t') && !(d == '\t' && *p == '\t')) ++p;
    if (ws && p == end) break;
    double v;
    const char* e = ParseNumber(p, end, &v);
    if (e == nullptr) {
      if (p == end || *p == d)
        throw Error(file_, row->line, col(p),
                    fmt::format("field {}: expected a number, found an empty field", row->values.size() + 1));
      throw Error(file_, row->line, col(p),
                  fmt::format("field {}: expected a number, found \"{}\"", row->values.size() + 1, Token(p, end, d)));
    }
    if (!std::isfinite(v))
      throw Error(file_, row->line, col(p),
                  fmt::format("field {}: expected a finite number, found \"{}\"", row->values.size() + 1,
                              Token(p, end, d)));
    row->values.push_back(v);
    p = e;
    if (ws) {
      if (p < end && *p != ' ' && *p != '\t')
        throw Error(file_, row->line, col(p),
                    fmt::format("after field {}: expected whitespace between numbers, found \"{}\"{}",
                                row->values.size(), std::string_view(p, 1),
                                *p == ',' ? " (comma-separated data: use --delimiter comma or --format csv)" : ""));
      continue;
    }
    while (p < end && (*p == ' ' || (*p == '\t' && d != '\t'))) ++p;
    if (p == end) break;
    if (*p != d)
      throw Error(file_, row->line, col(p),
                  fmt::format("after field {}: expected \"{}\" or the end of the line, found \"{}\"", row->values.size(),
                              ToString(delim_), std::string_view(p, 1)));
    ++p;
  }
  if (row->values.size() != fields_)
    throw Error(file_, row->line, col(end) ,
                fmt::format("expected {} fields, found {}", fields_, row->values.size()));
}

bool TableReader::Next(TableRow* row) {
  if (pending_) {
    const std::string first = std::move(*pending_);
    pending_.reset();
    row->line = pending_line_;
    Parse(first, row);
    return true;
  }
  std::string_view line;
  while (NextLine(&line)) {
    // Fast path: a data line starts with a digit, sign, dot or blank.
    std::size_t i = 0;
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i == line.size()) continue;
    if (comment_.find(line[i]) != std::string::npos) continue;
    row->line = line_;
    Parse(line, row);
    return true;
  }
  return false;
}

// ------------------------------------------------------------ RecordingReader

RecordingReader::RecordingReader(const std::vector<std::string>& files, const ReaderOptions& options)
    : files_(files), o_(options), format_(options.format) {
  if (const std::string e = o_.Validate(); !e.empty()) throw UsageError(e);
  if (files.empty()) throw UsageError("no recording file given");
  if (format_ == RecordingFormat::kAuto) format_ = files.size() == 2 ? RecordingFormat::kImuTk : RecordingFormat::kTable;
  if (format_ == RecordingFormat::kTable && files.size() != 1)
    throw UsageError(fmt::format("format csv reads one file; {} were given (two files: --format imu_tk, "
                                 "accelerometer file first)", files.size()));
  if (format_ == RecordingFormat::kImuTk && files.size() != 2)
    throw UsageError(fmt::format("format imu_tk reads two files, the accelerometer file then the gyro file; {} given",
                                 files.size()));
  time_factor_ = SecondsPer(o_.time_unit);
  gyro_factor_ = o_.gyro_scale * SiPer(o_.gyro_unit);
  accel_factor_ = o_.accel_scale * SiPer(o_.accel_unit);
  if (format_ == RecordingFormat::kImuTk) {
    const Delimiter d = o_.delimiter == Delimiter::kAuto ? Delimiter::kWhitespace : o_.delimiter;
    a_ = std::make_unique<TableReader>(files[0], d, o_.header, o_.comment_chars, o_.chunk_bytes);
    b_ = std::make_unique<TableReader>(files[1], d, o_.header, o_.comment_chars, o_.chunk_bytes);
    for (TableReader* r : {a_.get(), b_.get()})
      if (r->fields() != 4) {
        const std::string& l = r->first_data();
        throw Error(r->file(), r->first_data_line(), 0,
                    fmt::format("expected 4 {}fields per line (t x y z) in the imu_tk format, found {} in \"{}\"{}",
                                d == Delimiter::kWhitespace ? "whitespace-separated " : "", r->fields(),
                                l.substr(0, 60),
                                l.find(',') != std::string::npos && d == Delimiter::kWhitespace
                                    ? " (comma-separated data: use --delimiter comma)" : ""));
      }
    return;
  }
  a_ = std::make_unique<TableReader>(files[0], o_.delimiter, o_.header, o_.comment_chars, o_.chunk_bytes);
  const auto& h = a_->header();
  if (!h.empty() && h.size() != a_->fields())
    throw Error(files[0], a_->first_data_line(), 0,
                fmt::format("the header has {} names but the first data line has {} fields", h.size(), a_->fields()));
  for (std::size_t c = 0; c < 7; ++c) {
    const std::string& spec = o_.columns[c];
    int idx = -1;
    if (!spec.empty() && std::all_of(spec.begin(), spec.end(), [](char ch) { return std::isdigit(static_cast<unsigned char>(ch)); })) {
      idx = std::stoi(spec) - 1;
      if (idx < 0 || static_cast<std::size_t>(idx) >= a_->fields())
        throw Error(files[0], 1, 0, fmt::format("column map {}={}: the file has {} fields", kChannelNames[c], spec, a_->fields()));
    } else if (!spec.empty()) {
      for (std::size_t k = 0; k < h.size(); ++k)
        if (Lower(h[k]) == Lower(spec)) idx = static_cast<int>(k);
      if (idx < 0)
        throw Error(files[0], 1, 0, fmt::format("column map {}={}: no such column in the header ({})", kChannelNames[c],
                                                spec, fmt::join(h, ", ")));
    } else if (!h.empty()) {
      for (std::size_t k = 0; k < h.size() && idx < 0; ++k)
        for (const std::string& alias : kAliases[c])
          if (Lower(h[k]) == alias) idx = static_cast<int>(k);
      if (idx < 0)
        throw Error(files[0], 1, 1,
                    fmt::format("expected a column \"{}\" in the header, found {}; map it with --columns {}=NAME",
                                kChannelNames[c], fmt::join(h, ", "), kChannelNames[c]));
    } else {
      idx = static_cast<int>(c);
      if (static_cast<std::size_t>(idx) >= a_->fields())
        throw Error(files[0], 1, 0,
                    fmt::format("expected at least 7 fields (t gx gy gz ax ay az) without a header, found {}", a_->fields()));
    }
    col_[c] = idx;
  }
}

RecordingReader::~RecordingReader() = default;

std::size_t RecordingReader::first_line_length() const { return std::max<std::size_t>(a_->first_data().size(), 8); }

std::string RecordingReader::source() const {
  return files_.size() == 2 ? files_[0] + " + " + files_[1] : files_[0];
}

void RecordingReader::Skip(const std::string& message) {
  ++report_.skipped;
  if (report_.first_skipped.size() < 5) report_.first_skipped.push_back(message);
}

bool RecordingReader::NextTable(Sample* s) {
  TableRow& row = row_;
  while (true) {
    try {
      if (!a_->Next(&row)) return false;
    } catch (const Error& e) {
      if (!o_.skip_bad_lines) throw;
      Skip(e.what());
      continue;
    }
    const double t = row.values[col_[0]] * time_factor_;
    if (have_last_ && !(t > last_t_)) {
      Error e(a_->file(), row.line, 0,
              fmt::format("time {} s does not increase (previous sample at {} s)", t, last_t_));
      if (!o_.skip_bad_lines) throw e;
      Skip(e.what());
      continue;
    }
    last_t_ = t;
    have_last_ = true;
    s->t = t;
    s->gyro = Eigen::Vector3d(row.values[col_[1]], row.values[col_[2]], row.values[col_[3]]) * gyro_factor_;
    s->accel = Eigen::Vector3d(row.values[col_[4]], row.values[col_[5]], row.values[col_[6]]) * accel_factor_;
    return true;
  }
}

bool RecordingReader::ReadTriad(TableReader& r, std::size_t /*which*/, double* t, Eigen::Vector3d* v) {
  TableRow& row = row_;
  while (true) {
    try {
      if (!r.Next(&row)) return false;
    } catch (const Error& e) {
      if (!o_.skip_bad_lines) throw;
      Skip(e.what());
      continue;
    }
    *t = row.values[0] * time_factor_;
    *v = Eigen::Vector3d(row.values[1], row.values[2], row.values[3]);
    return true;
  }
}

bool RecordingReader::NextImuTk(Sample* s) {
  // Pull one accel and one gyro sample; join on equal timestamps.
  double ta = 0, tb = 0;
  Eigen::Vector3d va, vb;
  bool ha = ReadTriad(*a_, 0, &ta, &va);
  bool hb = ReadTriad(*b_, 1, &tb, &vb);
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
      if (tb < ta) hb = ReadTriad(*b_, 1, &tb, &vb);
      else ha = ReadTriad(*a_, 0, &ta, &va);
      continue;
    }
    if (have_last_ && !(ta > last_t_)) {
      Error e(a_->file(), a_->lines(), 1, fmt::format("time {} s does not increase (previous sample at {} s)", ta, last_t_));
      if (!o_.skip_bad_lines) throw e;
      Skip(e.what());
      ha = ReadTriad(*a_, 0, &ta, &va);
      hb = ReadTriad(*b_, 1, &tb, &vb);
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

bool RecordingReader::Next(Sample* s) {
  const bool ok = format_ == RecordingFormat::kImuTk ? NextImuTk(s) : NextTable(s);
  if (ok) ++report_.samples;
  report_.lines = static_cast<std::size_t>(a_->lines() + (b_ ? b_->lines() : 0));
  return ok;
}

Recording ReadRecording(const std::vector<std::string>& files, const ReaderOptions& options, ReadReport* report) {
  RecordingReader r(files, options);
  Recording rec;
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(files[0], ec);
  if (!ec) {
    // Lines in the file from the length of its first data line, 5 % spare.
    const std::size_t len = r.first_line_length() + 1;
    const std::size_t guess = static_cast<std::size_t>(1.05 * static_cast<double>(bytes) / static_cast<double>(len)) + 16;
    rec.t.reserve(guess);
    rec.gyro.reserve(guess);
    rec.accel.reserve(guess);
  }
  Sample s;
  while (r.Next(&s)) {
    rec.t.push_back(s.t);
    rec.gyro.push_back(s.gyro);
    rec.accel.push_back(s.accel);
  }
  if (report) *report = r.report();
  if (rec.t.empty()) {
    const ReadReport& rr = r.report();
    throw Error(fmt::format("{}: no valid samples{}", r.source(),
                            rr.skipped ? fmt::format(": all {} data lines were bad (first: {})", rr.skipped,
                                                     rr.first_skipped.front())
                                       : ""));
  }
  return rec;
}

}  // namespace strapcal
