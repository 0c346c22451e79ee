#include "strapcal/imu_csv.hpp"

#include <fast_float/fast_float.h>

#include <cmath>
#include <fmt/format.h>
#include <string_view>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"

namespace strapcal {

Recording ReadImuCsv(const std::string& file) { return ParseImuCsv(ReadFile(file), file); }

Recording ParseImuCsv(std::string_view text, const std::string& file) {
  Recording rec;
  const char* p = text.data();
  const char* end = p + text.size();
  if (text.empty()) throw Error(file, 1, 0, "empty file; expected the header t,gx,gy,gz,ax,ay,az");
  const char* eol = std::find(p, end, '\n');
  std::string_view header(p, static_cast<std::size_t>(eol - p));
  if (!header.empty() && header.back() == '\r') header.remove_suffix(1);
  int ncol = 0;
  if (header == "t,gx,gy,gz,ax,ay,az") ncol = 7;
  else if (header == "t,gx,gy,gz,ax,ay,az,temp_c") ncol = 8;
  else
    throw Error(file, 1, 1, fmt::format("expected the header t,gx,gy,gz,ax,ay,az, found \"{}\"", Printable(header, 80)));
  static const char* kNames[8] = {"t (s)", "gx (counts)", "gy (counts)", "gz (counts)",
                                  "ax (counts)", "ay (counts)", "az (counts)", "temp_c (deg C)"};
  const std::size_t guess = text.size() / 50;
  rec.t.reserve(guess);
  rec.gyro.reserve(guess);
  rec.accel.reserve(guess);
  p = eol == end ? end : eol + 1;
  long line = 1;
  double v[8];
  while (p < end) {
    ++line;
    const char* line_start = p;
    if (*p == '\n' || (*p == '\r' && p + 1 < end && p[1] == '\n')) {
      p = std::find(p, end, '\n') + 1;
      continue;
    }
    for (int c = 0; c < ncol; ++c) {
      auto r = fast_float::from_chars(p, end, v[c]);
      const long col = static_cast<long>(p - line_start) + 1;
      if (r.ec != std::errc()) {
        const char* q = p;
        while (q < end && *q != ',' && *q != '\n' && *q != '\r') ++q;
        throw Error(file, line, col,
                    fmt::format("column {} \"{}\": expected a number, found \"{}\"", c + 1, kNames[c],
                                Printable(std::string_view(p, static_cast<std::size_t>(q - p)))));
      }
      if (!std::isfinite(v[c]))
        throw Error(file, line, col, fmt::format("column {} \"{}\": expected a finite number, found {}", c + 1, kNames[c], v[c]));
      p = r.ptr;
      const char want = c + 1 < ncol ? ',' : '\n';
      if (p < end && *p == '\r' && want == '\n') ++p;
      if (p >= end && want == '\n') break;
      if (p >= end || *p != want) {
        const long at = static_cast<long>(p - line_start) + 1;
        if (want == ',')
          throw Error(file, line, at, fmt::format("expected {} comma-separated columns, found {}", ncol, c + 1));
        throw Error(file, line, at, fmt::format("expected {} columns, found more", ncol));
      }
      ++p;
    }
    if (!rec.t.empty() && !(v[0] > rec.t.back()))
      throw Error(file, line, 1, fmt::format("time {} s does not increase (previous sample at {} s)", v[0], rec.t.back()));
    rec.t.push_back(v[0]);
    rec.gyro.emplace_back(v[1], v[2], v[3]);
    rec.accel.emplace_back(v[4], v[5], v[6]);
  }
  if (rec.t.empty()) throw Error(file, 2, 0, "no samples after the header");
  return rec;
}

}  // namespace strapcal
