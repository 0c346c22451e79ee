// libFuzzer target: bytes from a serial device as `strapcal serve` reads them (FieldSession::
// FeedText, split at an arbitrary point as reads split them). A device may send anything: no
// input may throw, crash or make the page's status unreadable.
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "fuzz_main.hpp"
#include "strapcal/field_session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string dir = [] {
    const auto p = std::filesystem::temp_directory_path() / ("strapcal_fuzz_field_" + std::to_string(::getpid()));
    return p.string();
  }();
  static const strapcal::ImuPreset imu = strapcal::MakeImuPreset("nav-fog", 1);
  std::filesystem::remove_all(dir);
  strapcal::FieldSetup s;
  s.procedure = strapcal::ProcedurePreset("best6", 45);
  s.site = strapcal::Site::At(45, 0);
  s.prior = imu.nominal;
  s.reader = strapcal::ImuCsvReaderOptions();
  s.source_name = "fuzz";
  s.options.min_dwell_s = 1;
  s.options.settle_s = 0.05;
  return strapcal::fuzz::Guard([&] {
    strapcal::FieldSession session(dir, s);
    const std::size_t cut = size ? data[0] % (size + 1) : 0;
    const std::string_view text(reinterpret_cast<const char*>(data), size);
    try {
      session.FeedText(text.substr(0, cut), 1);
      session.FeedText(text.substr(cut), 2);
      session.Tick(1e6);
      const auto j = nlohmann::json::parse(session.StatusJson());
      if (!j.contains("errors")) std::abort();
      const auto samples = nlohmann::json::parse(session.SamplesJson(0));
      const auto geometry = nlohmann::json::parse(session.GeometryJson());
      if (!samples.contains("t") || !geometry.contains("done")) std::abort();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "the stream made the session throw: %s\n", e.what());
      std::abort();
    }
  });
}
