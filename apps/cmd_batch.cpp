// strapcal batch: a production batch of units calibrated in parallel, around RunBatch() (batch.hpp).
#include <fmt/format.h>

#include <cmath>

#include "commands.hpp"
#include "progress.hpp"
#include "strapcal/batch.hpp"
#include "strapcal/error.hpp"

namespace strapcal::cli {

void AddBatch(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "batch", "Calibrate a production batch (one unit per serial number) in parallel: one result per unit and a "
               "summary with pass/fail against the manifest's limits (docs/batch.md)");
  struct Args {
    std::string manifest, out;
    int jobs = 0;
    bool retry_failed = false, quiet = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("manifest", a->manifest, "Batch manifest (strapcal-batch JSON, docs/batch.md)")->required();
  cmd->add_option("--out,-o", a->out,
                  "Output directory: units/SERIAL.json (or .failure.json), summary.csv, summary.json; units done "
                  "there by an earlier run are skipped")
      ->required();
  cmd->add_option("--jobs,-j", a->jobs, "Units calibrated at once (threads; 0: every core; at most 1024)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  cmd->add_flag("--retry-failed", a->retry_failed, "Calibrate again the units done that did not pass");
  cmd->add_flag("--quiet,-q", a->quiet, "No progress bar; print only the units that did not pass");
  cmd->callback([a] {
    const Manifest m = LoadManifest(a->manifest);  // a bad manifest stops here, before anything is written
    BatchOptions o;
    o.out_dir = a->out;
    o.jobs = a->jobs;
    o.retry_failed = a->retry_failed;
    ProgressBar bar(!a->quiet);
    o.progress = [&bar](const BatchProgress& p) {
      const double rate = p.elapsed_s > 0 ? static_cast<double>(p.done - p.skipped) / p.elapsed_s : 0;
      const double eta = rate > 0 ? static_cast<double>(p.total - p.done) / rate : NAN;
      bar.Show(p.total ? static_cast<double>(p.done) / static_cast<double>(p.total) : 1.0,
               fmt::format("{}/{} units, {} not passed, {:.2f} units/s{}", p.done, p.total, p.failed, rate,
                           std::isfinite(eta) ? fmt::format(", {:.0f} s left", eta) : ""));
    };
    const BatchSummary s = RunBatch(m, o);
    bar.Done();
    fmt::print("{}", s.Table());
    if (!a->quiet) fmt::print("summary: {0}/summary.csv, {0}/summary.json; results: {0}/units/\n", a->out);
    if (s.failed + s.errors > 0)
      throw Error(fmt::format("{} of {} units did not pass (summary.csv says why)", s.failed + s.errors, s.units.size()));
  });
}

}  // namespace strapcal::cli
