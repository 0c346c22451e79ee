// strapcal demo: the paper replayed on the embedded default. Simulates the
// paper's FOG IMU at the paper's site through the traditional procedures (rate
// test and 24 positions on a precise table) and a field session (six positions
// set by hand, 1 deg placement error, no table), calibrates with the traditional
// and the norm methods, and compares everything with truth.
#include <chrono>
#include <filesystem>
#include <fmt/format.h>

#include "commands.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/error.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/report.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {

void AddDemo(CLI::App& app) {
  auto* cmd = app.add_subcommand("demo", "Replay the paper: traditional vs field norm calibration on a simulated FOG IMU");
  struct Args {
    std::string out = "out/demo";
    std::uint64_t seed = 2024;
    bool force = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--out,-o", a->out, "Output directory")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Random seed")->check(WholeNumber(~0ULL))->capture_default_str();
  cmd->add_flag("--force", a->force, "Overwrite the files of an earlier demo in the output directory");
  cmd->callback([a] {
    namespace fs = std::filesystem;
    const auto t0 = std::chrono::steady_clock::now();
    std::string shown = a->out;
    while (shown.size() > 1 && shown.back() == '/') shown.pop_back();
    // Everything is written in a temporary directory beside the output (the
    // demo reads back its sessions), then moved into place all at once.
    OutputSet outs(a->force);
    CheckOutputDirectory(shown);
    if (!a->force && IsDirectory(shown) && !fs::is_empty(shown))
      throw UsageError(shown + ": exists already and is not empty; use --force to overwrite the demo's files in it");
    const std::string out = outs.StageDirectory(shown);
    // What the files say: the final names, not the temporary directory's.
    auto final_names = [&](std::string s) {
      for (std::size_t q = s.find(out); q != std::string::npos; q = s.find(out, q + shown.size())) s.replace(q, out.size(), shown);
      return s;
    };
    const Site site = Site::At(43.88, 220.0);
    const ImuPreset imu = MakeImuPreset("paper-fog", a->seed);
    fmt::print("strapcal demo: the paper's FOG IMU (true K, B = its Tables 1 and 2) at {:.2f} N, {:.0f} m, g = {:.6f} m/s^2\n\n",
               site.latitude_deg, site.height_m, site.gravity_mps2);

    struct Run {
      std::string name, procedure;
      double placement_deg, dwell_s;
      std::string what;
    };
    const std::vector<Run> runs = {
        {"rate", "rate", 5.0 / 3600, 60, "rate test on a precise table: z, y, x up, +-10 deg/s, 5 whole turns each"},
        {"paper24", "paper24", 5.0 / 3600, 300, "24 positions on a precise table (5 arcsec), 300 s each"},
        {"field", "best6", 1.0, 300, "field: 6 positions set by hand (1 deg placement error), no table, 300 s each"}};
    ImuModel field_truth;
    double session_s = 0;
    for (std::size_t i = 0; i < runs.size(); ++i) {
      const Run& r = runs[i];
      SimulationOptions o;
      o.seed = a->seed + 1 + i;
      o.rate_hz = 100;
      o.dwell_s = r.dwell_s;
      o.placement_error_deg = r.placement_deg;
      const Procedure p = r.procedure == "rate" ? ProcedurePreset("rate", site.latitude_deg, units::DegToRad(10), 5)
                                                : ProcedurePreset(r.procedure, site.latitude_deg);
      SimulationTruth tr;
      const Session ses = SimulateToDirectory(imu, p, site, o, out + "/" + r.name, &tr);
      if (r.name == "field") {
        session_s = ses.positions.back().end_s - ses.positions.front().start_s;
        // Truth for the comparison: the field session's bias (turn-on + its mean drift).
        field_truth = tr.imu;
        field_truth.gyro.bias = tr.gyro_session_bias;
        field_truth.accel.bias = tr.accel_session_bias;
      }
      fmt::print("  simulated {:<8} {}\n", r.name, r.what);
    }
    if (fs::exists(out + "/truth.json")) fs::remove(out + "/truth.json");
    fs::copy_file(out + "/field/truth.json", out + "/truth.json");

    struct Cal {
      std::string dir, method, sensor, file, label;
    };
    const std::vector<Cal> cals = {{"rate", "rate", "gyro", "rate.json", "rate"},
                                   {"paper24", "pos24", "accel", "pos24.json", "pos24"},
                                   {"field", "norm-iterative", "both", "field-norm-iterative.json", "norm-iterative"},
                                   {"field", "tilt-aided", "both", "field-tilt-aided.json", "tilt-aided"}};
    std::vector<CalibrationResult> results;
    fmt::print("\n");
    for (const Cal& c : cals) {
      CalibrateOptions o;
      o.method = ParseMethod(c.method);
      o.sensor = ParseSensorChoice(c.sensor);
      CalibrationResult r = CalibrateSession(out + "/" + c.dir, o);
      if (r.status != CalibrationStatus::kConverged) throw Error(final_names(r.message));
      r.source = final_names(r.source);
      WriteFileAtomic(out + "/" + c.file, ToJson(r));
      fmt::print("{}", r.BriefReport());
      results.push_back(std::move(r));
    }
    // The traditional calibration as the paper has it: gyros by rate, accelerometers by 24 positions.
    CalibrationResult trad;
    trad.method = "traditional";
    trad.site = site;
    trad.source = shown + "/rate + " + shown + "/paper24";
    trad.gyro = results[0].gyro;
    trad.accel = results[1].accel;
    WriteFileAtomic(out + "/traditional.json", ToJson(trad));
    // Sessions an hour apart see different bias: the bias instability's drift over a
    // session (1-sigma, from the IMU's noise specification) enters the combined sigma.
    CompareOptions co;
    co.gyro_bias_repeatability_radps = BiasInstabilityWindowSd(imu.nominal.gyro.bias_instability(0), session_s);
    co.accel_bias_repeatability_mps2 = BiasInstabilityWindowSd(imu.nominal.accel.bias_instability(0), session_s);
    co.truth_source = shown + "/field";
    const Comparison cmp =
        Compare({trad, results[2], results[3]}, {"traditional", "norm-iterative", "tilt-aided"}, field_truth, co);
    WriteFileAtomic(out + "/comparison.json", cmp.ToJson());
    WriteFileAtomic(out + "/comparison.csv", cmp.ToCsv());
    fmt::print("\nTraditional (rate test + 24 positions) against the field norm methods, and each against truth:\n{}", cmp.Table());

    // Verdict: do the field results agree with the traditional ones within their combined sigma?
    int agree = 0, total = 0;
    double worst = 0;
    for (const auto& ch : cmp.channels)
      for (const auto& d : ch.differences) {
        for (double s : {d.scale_factor_sigma, d.bias_sigma}) {
          ++total;
          agree += std::abs(s) <= 3.0;
          worst = std::max(worst, std::abs(s));
        }
      }
    fmt::print("\nverdict: {} of {} field-vs-traditional differences within 3 combined sigma (largest {:.2f} sigma)\n",
               agree, total, worst);

    // The HTML report of all of it (docs/report.md).
    const auto tr0 = std::chrono::steady_clock::now();
    ReportInput rin;
    rin.title = "strapcal demo: traditional vs field norm calibration of the paper's FOG IMU";
    rin.results = {trad, results[2], results[3]};
    rin.labels = {"traditional", "norm-iterative", "tilt-aided"};
    rin.truth = field_truth;
    rin.compare = co;
    for (const Run& r : runs) rin.sessions.push_back(out + "/" + r.name);
    ReportStats rst;
    WriteFileAtomic(out + "/report.html", final_names(ReportHtml(rin, {}, &rst)));
    const double rsecs = std::chrono::duration<double>(std::chrono::steady_clock::now() - tr0).count();
    fmt::print("report: {}/report.html ({:.1f} kB, {} charts, {:.2f} s)\n", shown, rst.bytes / 1e3, rst.charts, rsecs);

    outs.Commit();
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print("wrote {}/: rate/, paper24/, field/ (sessions), rate.json, pos24.json, traditional.json, "
               "field-norm-iterative.json, field-tilt-aided.json, comparison.json, comparison.csv, truth.json, "
               "report.html ({:.1f} s)\n",
               shown, secs);
  });
}

}  // namespace strapcal::cli
