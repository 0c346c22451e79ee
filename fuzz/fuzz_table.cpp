// libFuzzer target: the one reader on delimited text (RecordingReader, format
// csv), with every option. The first 8 bytes choose the options (delimiter,
// header, column map, time unit and rate, units, scales, skipping, comment
// characters, required channels, chunked file or text in memory); the rest
// is the table.
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fuzz_main.hpp"
#include "strapcal/reader.hpp"

namespace {

const char* kColumnMaps[] = {"",          "t=1,gx=2,gy=3,gz=4,ax=5,ay=6,az=7", "t=time,gx=wx",  "gx=section",
                             "t=counter", "t=2,gx=3,gy=4,gz=5,ax=6,ay=7,az=8", "gx=9999999999", "az=1,ax=1"};
const char* kComments[] = {"#%", "", "#", "t"};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 8) return 0;
  using namespace strapcal;
  ReaderOptions o;
  o.format = RecordingFormat::kTable;
  o.delimiter = static_cast<Delimiter>(data[0] % 5);
  o.header = data[1] % 3 == 0 ? std::nullopt : std::optional<bool>(data[1] % 3 == 1);
  o.time_unit = static_cast<TimeUnit>(data[2] % 5);
  o.rate_hz = data[2] & 0x80 ? 0.5 + (data[3] & 0x7f) : 0.0;
  o.gyro_unit = static_cast<ValueUnit>(data[4] % 8);
  o.accel_unit = static_cast<ValueUnit>((data[4] >> 3) % 8);
  o.gyro_scale = data[4] & 0x40 ? -1e-3 : 1.0;
  o.skip_bad_lines = data[5] & 1;
  o.comment_chars = kComments[(data[5] >> 1) % 4];
  for (int c = 1; c < 7; ++c) o.required[c] = !(data[5] & 0x80) || c == 1;
  const bool in_file = data[6] & 1;
  o.chunk_bytes = 4096;
  const std::string text(reinterpret_cast<const char*>(data) + 8, size - 8);
  const std::string path = "/dev/shm/strapcal_fuzz_table_" + std::to_string(::getpid()) + ".csv";
  return fuzz::Guard([&] {
    o.SetColumns(kColumnMaps[data[7] % 8]);
    std::unique_ptr<RecordingReader> r;
    if (in_file) {
      std::FILE* f = std::fopen(path.c_str(), "wb");
      if (!f) std::abort();
      std::fwrite(text.data(), 1, text.size(), f);
      std::fclose(f);
      r = std::make_unique<RecordingReader>(std::vector<std::string>{path}, o);
    } else {
      r = std::make_unique<RecordingReader>(std::vector<InMemoryFile>{{"fuzz.csv", text}}, o);
    }
    // What the reader promises: finite values in the mapped channels, strictly increasing time.
    Sample s;
    double last = -INFINITY;
    while (r->Next(&s)) {
      if (!std::isfinite(s.t) || !(s.t > last)) std::abort();
      last = s.t;
      for (int a = 0; a < 3; ++a) {
        if (r->has_channel(1 + a) && !std::isfinite(s.gyro(a))) std::abort();
        if (r->has_channel(4 + a) && !std::isfinite(s.accel(a))) std::abort();
      }
    }
  });
}
