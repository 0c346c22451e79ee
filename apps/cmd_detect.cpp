// strapcal detect: static intervals of a recording, as JSON.
#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "recording_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/static_detector.hpp"

namespace strapcal::cli {
namespace {

nlohmann::json Vec(const Eigen::Vector3d& v) { return nlohmann::json::array({v(0), v(1), v(2)}); }

}  // namespace

std::string IntervalsToJson(const StaticDetection& d, const std::string& source, const ReaderOptions& ro) {
  nlohmann::ordered_json j;
  j["format"] = "strapcal-intervals";
  j["version"] = 1;
  j["source"] = source;
  j["units"] = {{"time", "s"}, {"gyro", ToString(ro.gyro_unit)}, {"accel", ToString(ro.accel_unit)}};
  j["base_variance"] = d.init_variance;
  j["multiplier"] = d.multiplier;
  j["threshold"] = d.threshold;
  j["criterion"] = "chi2/dof of the m9 norm fit of the interval means (lowest kept)";
  nlohmann::ordered_json cand = nlohmann::ordered_json::array();
  for (const auto& c : d.candidates) {
    nlohmann::ordered_json x;
    x["multiplier"] = c.multiplier;
    x["threshold"] = c.threshold;
    x["intervals"] = c.intervals;
    if (c.usable) x["chi2_per_dof"] = c.chi2_per_dof;
    else x["refused"] = c.note;
    cand.push_back(x);
  }
  j["candidates"] = cand;
  nlohmann::ordered_json iv = nlohmann::ordered_json::array();
  for (const auto& s : d.intervals) {
    nlohmann::ordered_json x;
    x["label"] = s.mean.label;
    x["start_s"] = s.mean.start_s;
    x["end_s"] = s.mean.end_s;
    x["duration_s"] = s.duration_s();
    x["first_sample"] = s.i0;
    x["samples"] = s.i1 - s.i0;
    x["accel_mean"] = Vec(s.mean.accel);
    x["accel_noise_sd"] = Vec(s.mean.accel_sd);
    x["accel_mean_sem"] = Vec(s.mean.accel_sem);
    x["gyro_mean"] = Vec(s.mean.gyro);
    x["gyro_noise_sd"] = Vec(s.mean.gyro_sd);
    x["gyro_mean_sem"] = Vec(s.mean.gyro_sem);
    iv.push_back(x);
  }
  j["intervals"] = iv;
  return j.dump(2) + "\n";
}

void AddDetect(CLI::App& app) {
  auto* cmd = app.add_subcommand("detect", "Detect the static intervals of a recording (imu_tk's variance scheme)");
  struct Args {
    std::vector<std::string> files;
    ReaderArgs reader;
    StaticDetectorOptions det;
    std::string out;
    bool force = false, quiet = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("recording", a->files, "Recording file(s): one table, or the imu_tk pair (accel file, gyro file)")
      ->required();
  AddReaderOptions(cmd, &a->reader);
  AddDetectorOptions(cmd, &a->det);
  cmd->add_option("--out,-o", a->out, "Intervals file (strapcal-intervals JSON)")->required();
  cmd->add_flag("--force", a->force, "Overwrite an existing output");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->callback([a] {
    const ReaderOptions ro = a->reader.Resolve();
    if (const std::string e = a->det.Validate(); !e.empty()) throw UsageError(e);
    RefuseExisting(a->out, a->force);
    ReadReport rep;
    const Recording rec = ReadRecording(a->files, ro, &rep);
    const StaticDetection d = DetectStatic(rec, a->det);
    const std::string src = a->files.size() == 2 ? a->files[0] + " + " + a->files[1] : a->files[0];
    WriteFileAtomic(a->out, IntervalsToJson(d, src, ro));
    if (rep.skipped) fmt::print(stderr, "warning: {}\n", rep.Summary());
    if (a->quiet) return;
    fmt::print("{}\n", d.BriefReport());
    fmt::print("{:<5} {:>10} {:>10} {:>9} {:>8}\n", "", "start (s)", "end (s)", "dur (s)", "samples");
    for (const auto& s : d.intervals)
      fmt::print("{:<5} {:>10.3f} {:>10.3f} {:>9.3f} {:>8}\n", s.mean.label, s.mean.start_s, s.mean.end_s, s.duration_s(),
                 s.i1 - s.i0);
    fmt::print("intervals: {}\n", a->out);
  });
}

}  // namespace strapcal::cli
