// strapcal detect: static intervals of a recording, as JSON, and a session template from them.
#include <filesystem>
#include <memory>
#include <optional>
#include <fmt/format.h>

#include "commands.hpp"
#include "recording_options.hpp"
#include "unused_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/error.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/session.hpp"
#include "strapcal/static_detector.hpp"

namespace strapcal::cli {
namespace {

// The recording's files as the session file at `session` should name them.
std::vector<std::string> RelativeTo(const std::string& session, const std::vector<std::string>& files) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::absolute(session).parent_path();
  std::vector<std::string> out;
  for (const auto& f : files) out.push_back(fs::absolute(f).lexically_relative(dir).string());
  return out;
}

}  // namespace

void AddDetect(CLI::App& app) {
  auto* cmd = app.add_subcommand("detect", "Detect the static intervals of a recording (imu_tk's variance scheme)");
  struct Args {
    std::vector<std::string> files;
    ReaderArgs reader;
    StaticDetectorOptions det;
    std::string out, session, prior;
    bool force = false, quiet = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("recording", a->files, "Recording file(s): one table, or the imu_tk pair (accel file, gyro file)")
      ->required();
  AddReaderOptions(cmd, &a->reader);
  AddDetectorOptions(cmd, &a->det);
  cmd->add_option("--out,-o", a->out, "Intervals file (strapcal-intervals JSON)");
  cmd->add_option("--write-session", a->session,
                  "Also write a session template (session.json, docs/session.md) to check, edit and pass to "
                  "calibrate --session");
  cmd->add_option("--prior", a->prior,
                  "Factory parameters (JSON like truth.json): the template's nominal values; their signs say which "
                  "axis is up, their gyro scale turns the motions into angles (recordings in counts)");
  cmd->add_flag("--force", a->force, "Overwrite existing outputs");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->callback([a, cmd] {
    if (a->out.empty() && a->session.empty()) throw UsageError("give --out FILE (intervals) and/or --write-session FILE");
    RefuseGiven(*cmd, a->session.empty(), {"--prior"},
                "it gives the nominal values of the session template, and there is none without "
                "--write-session");
    const ReaderOptions ro = a->reader.Resolve(ReaderOptions{});
    if (const std::string e = a->det.Validate(); !e.empty()) throw UsageError(e);
    OutputSet outs(a->force);
    DeclareInputs(outs, a->files, "the recording");
    outs.Input(a->prior, "--prior");
    outs.Output(a->out, "--out");
    outs.Output(a->session, "--write-session");
    const Prior prior = a->prior.empty() ? Prior{} : LoadPrior(a->prior);
    // Regular files are read in passes and never held (docs/detect.md#memory);
    // a pipe cannot be read twice, so it is read into memory.
    bool regular = true;
    for (const auto& f : a->files) regular = regular && std::filesystem::is_regular_file(f);
    std::optional<Recording> held;
    std::unique_ptr<SampleSource> src;
    ReadReport rep;
    if (regular) {
      src = std::make_unique<FileSource>(a->files, ro);
    } else {
      held = ReadRecording(a->files, ro, &rep);
      src = std::make_unique<RecordingSource>(*held);
    }
    const StaticDetection d = DetectStatic(*src, a->det);
    if (regular) rep = static_cast<FileSource&>(*src).report();
    Session tmpl;
    if (!a->session.empty()) {
      SessionTemplateOptions so;
      so.gyro_unit = ro.gyro_unit;
      so.accel_unit = ro.accel_unit;
      so.gyro_prior = prior.gyro;
      so.accel_prior = prior.accel;
      so.recording = RelativeTo(a->session, a->files);
      tmpl = SessionTemplate(*src, d, so);
      if (ro.time_unit == TimeUnit::kSamples || !ro.HasTimeColumn()) tmpl.sample_rate_hz = ro.rate_hz;
    }
    if (!a->out.empty()) WriteFileAtomic(a->out, ToJson(d, src->source(), ro.gyro_unit, ro.accel_unit));
    if (!a->session.empty()) SaveSession(tmpl, a->session);
    outs.Commit();
    if (rep.skipped) fmt::print(stderr, "warning: {}\n", rep.Summary());
    if (a->quiet) return;
    fmt::print("{}\n", d.BriefReport());
    fmt::print("{:<5} {:>10} {:>10} {:>9} {:>8}\n", "", "start (s)", "end (s)", "dur (s)", "samples");
    for (const auto& s : d.intervals)
      fmt::print("{:<5} {:>10.3f} {:>10.3f} {:>9.3f} {:>8}\n", s.mean.label, s.mean.start_s, s.mean.end_s, s.duration_s(),
                 s.i1 - s.i0);
    if (!a->out.empty()) fmt::print("intervals: {}\n", a->out);
    if (!a->session.empty())
      fmt::print("session template: {} ({} positions, {} rotations; check it, then calibrate --session)\n", a->session,
                 tmpl.positions.size(), tmpl.rotations.size());
  });
}

}  // namespace strapcal::cli
