// libFuzzer target: the one reader on the imu_tk pair (RecordingReader, format
// imu_tk). The first 3 bytes choose the options and where the input splits
// into the accelerometer file and the gyro file; the rest are the two files.
#include <cmath>
#include <cstdlib>
#include <string>

#include "fuzz_main.hpp"
#include "strapcal/reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 3) return 0;
  using namespace strapcal;
  ReaderOptions o;
  o.format = RecordingFormat::kImuTk;
  o.delimiter = data[0] & 1 ? Delimiter::kAuto : static_cast<Delimiter>(data[0] % 5);
  o.skip_bad_lines = data[0] & 0x10;
  if (data[0] & 0x20) {
    o.time_unit = TimeUnit::kSamples;
    o.rate_hz = 100;
  }
  o.header = data[1] % 3 == 0 ? std::nullopt : std::optional<bool>(data[1] % 3 == 1);
  const std::string rest(reinterpret_cast<const char*>(data) + 3, size - 3);
  const std::size_t cut = rest.size() * data[2] / 255;
  const std::vector<InMemoryFile> files = {{"acc.mat", rest.substr(0, cut)}, {"gyro.mat", rest.substr(cut)}};
  return fuzz::Guard([&] {
    RecordingReader r(files, o);
    Sample s;
    double last = -INFINITY;
    while (r.Next(&s)) {
      if (!std::isfinite(s.t) || !(s.t > last) || !s.gyro.allFinite() || !s.accel.allFinite()) std::abort();
      last = s.t;
    }
  });
}
