#include "strapcal/imu_csv.hpp"

#include "strapcal/reader.hpp"

namespace strapcal {

Recording ReadImuCsv(const std::string& file) { return ReadRecording({file}, ImuCsvReaderOptions()); }

Recording ParseImuCsv(std::string_view text, const std::string& name) {
  return ReadRecording(std::vector<InMemoryFile>{{name, std::string(text)}}, ImuCsvReaderOptions());
}

}  // namespace strapcal
