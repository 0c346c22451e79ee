// strapcal report: one self-contained HTML page (summary, verdict, comparison table and
// uPlot charts) from calibration results, failure records, sessions and an Allan analysis.
#include <chrono>
#include <filesystem>
#include <fmt/format.h>

#include "commands.hpp"
#include "recording_options.hpp"
#include "unused_options.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/report.hpp"
#include "strapcal/thermal.hpp"

namespace strapcal::cli {

void AddReport(CLI::App& app) {
  auto* cmd = app.add_subcommand("report", "Write a self-contained HTML report (charts inlined, no network)");
  struct Args {
    std::vector<std::string> files, labels, sessions;
    std::string truth, allan, out, title = "strapcal calibration report";
    std::size_t max_points = 4000;
    bool force = false, quiet = false;
    ReaderArgs reader;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("results", a->files,
                  "Result files (strapcal-calibration JSON) and failure records (calibrate --report-failure)")
      ->required();
  cmd->add_option("--label", a->labels, "A name per result, in order (default: its method, or the file stem)");
  cmd->add_option("--truth", a->truth, "truth.json of the simulated IMU");
  cmd->add_option("--allan", a->allan, "Allan deviation (strapcal allan --out JSON) to plot");
  cmd->add_option("--session", a->sessions, "Session (directory or session.json) whose recording to plot (repeatable)");
  cmd->add_option("--title", a->title, "Page title")->capture_default_str();
  cmd->add_option("--max-points", a->max_points, "Longer recordings are drawn as a min/max envelope of this many points")
      ->check(WholeNumber(100'000'000))
      ->capture_default_str();
  cmd->add_option("--out,-o", a->out, "Output HTML file")->required();
  cmd->add_flag("--force", a->force, "Overwrite an existing output file");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  // Reader flags replace the sessions' own (strapcal's imu.csv with each session's units).
  AddReaderOptions(cmd, &a->reader, ImuCsvReaderOptions());
  cmd->callback([a, cmd] {
    RefuseGiven(*cmd, a->sessions.empty(),
                {"--max-points", "--format", "--delimiter", "--header", "--columns", "--time-unit", "--rate",
                 "--gyro-unit", "--accel-unit", "--gyro-scale", "--accel-scale", "--comment", "--skip-bad-lines"},
                "it is for the recordings of --session, and none is given");
    const auto t0 = std::chrono::steady_clock::now();
    OutputSet outs(a->force);
    DeclareInputs(outs, a->files, "a result");
    outs.Input(a->truth, "--truth");
    outs.Input(a->allan, "--allan");
    for (const auto& s : a->sessions) DeclareSessionInputs(outs, s);
    outs.Output(a->out, "--out");
    ReportInput in;
    in.title = a->title;
    std::vector<std::string> result_files;
    for (const auto& f : a->files) {
      const std::string text = ReadFile(f);
      if (IsCalibrationFailureJson(text)) {
        in.failures.push_back(CalibrationFailureFromJson(text, f));
      } else {
        in.results.push_back(CalibrationFromJson(text, f));
        in.thermal.resize(in.results.size());
        in.thermal.back() = ThermalModelFromJsonText(text, f);
        // Only an estimate is drawn as one: converged, or kept unconverged (its warning says so on the page).
        const CalibrationResult& r = in.results.back();
        std::vector<std::pair<std::string, CalibrationStatus>> statuses = {{"", r.status}};
        for (const auto& t : {r.gyro, r.accel})
          if (t) statuses.push_back({std::string(ToString(t->sensor)) + " ", t->status});
        for (const auto& [who, st] : statuses)
          if (st != CalibrationStatus::kConverged && st != CalibrationStatus::kNoConvergence)
            throw Error(fmt::format("{}: {}status \"{}\": it holds no estimate to report; report the failure with "
                                    "the record of calibrate --report-failure instead", f, who, ToString(st)));
        result_files.push_back(f);
      }
    }
    in.labels = a->labels;
    if (in.labels.empty())
      for (std::size_t i = 0; i < in.results.size(); ++i) {
        int same = 0;
        for (const auto& o : in.results) same += o.method == in.results[i].method;
        in.labels.push_back(same > 1 ? std::filesystem::path(result_files[i]).stem().string() : in.results[i].method);
      }
    if (!a->truth.empty()) in.truth = LoadImuModel(a->truth);
    if (!a->allan.empty()) {
      in.allan_json = ReadFile(a->allan);
      in.allan_source = a->allan;
    }
    in.sessions = a->sessions;
    ReportOptions o;
    o.max_recording_points = a->max_points;
    if (a->reader.Given()) o.reader = a->reader.Resolve(ImuCsvReaderOptions());
    if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
    ReportStats st;
    const std::string html = ReportHtml(in, o, &st);
    WriteFileAtomic(a->out, html);
    outs.Commit();
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!a->quiet)
      fmt::print("report: {} ({:.1f} kB, {} charts, {} samples per channel drawn as {} points, {:.2f} s)\n", a->out,
                 st.bytes / 1e3, st.charts, st.recording_samples, st.recording_points, secs);
  });
}

}  // namespace strapcal::cli
