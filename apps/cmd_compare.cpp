// strapcal compare: the paper's Table-4-versus-Tables-1/2 view of several results.
#include <cmath>
#include <filesystem>
#include <fmt/format.h>

#include "commands.hpp"
#include "unused_options.hpp"
#include "strapcal/parameter_check.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/error.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {

void AddCompare(CLI::App& app) {
  auto* cmd = app.add_subcommand("compare", "Compare calibration results side by side (and against truth)");
  struct Args {
    std::vector<std::string> files, labels;
    std::string truth, out_json, out_csv;
    bool quiet = false, force = false;
    double gyro_rep_degph = 0, accel_rep_ug = 0;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("results", a->files, "Result files (strapcal-calibration JSON)")->required();
  cmd->add_option("--label", a->labels, "A name per result, in order (default: its method)");
  cmd->add_option("--truth", a->truth, "truth.json of the simulated IMU");
  cmd->add_option("--json", a->out_json, "Write the comparison as JSON");
  cmd->add_option("--csv", a->out_csv, "Write the comparison as CSV");
  cmd->add_option("--gyro-bias-repeatability-degph", a->gyro_rep_degph,
                  "1-sigma gyro bias change between sessions (deg/h), added to differences between sessions")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--accel-bias-repeatability-ug", a->accel_rep_ug,
                  "1-sigma accelerometer bias change between sessions (ug), added likewise")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_flag("--force", a->force, "Overwrite existing output files");
  cmd->callback([a, cmd] {
    for (const auto& [flag, v] : {std::pair{"--gyro-bias-repeatability-degph", a->gyro_rep_degph},
                                  std::pair{"--accel-bias-repeatability-ug", a->accel_rep_ug}})
      if (!std::isfinite(v)) throw UsageError(fmt::format("{}: {} is not a number; expected a finite value >= 0", flag, v));
    RefuseGiven(*cmd, a->files.size() < 2 && a->truth.empty(),
                {"--gyro-bias-repeatability-degph", "--accel-bias-repeatability-ug"},
                "it widens bias differences between sessions, and one result without --truth has none");
    if (!a->labels.empty() && a->labels.size() != a->files.size())
      throw UsageError(fmt::format("--label: {} labels for {} results; give one per result, in order", a->labels.size(),
                                   a->files.size()));
    OutputSet outs(a->force);
    DeclareInputs(outs, a->files, "a result");
    outs.Input(a->truth, "--truth");
    outs.Output(a->out_json, "--json");
    outs.Output(a->out_csv, "--csv");
    std::vector<CalibrationResult> rs;
    for (const auto& f : a->files) {
      rs.push_back(LoadCalibration(f));
      for (Sensor s : {Sensor::kGyro, Sensor::kAccel})
        if (s == Sensor::kGyro ? rs.back().gyro.has_value() : rs.back().accel.has_value()) UsableTriad(rs.back(), s, f, "compare");
    }
    std::vector<std::string> labels = a->labels;
    if (labels.empty())
      for (std::size_t i = 0; i < rs.size(); ++i) {
        // Two results of one method: tell them apart by file stem.
        int same = 0;
        for (const auto& o : rs) same += o.method == rs[i].method;
        labels.push_back(same > 1 ? std::filesystem::path(a->files[i]).stem().string() : rs[i].method);
      }
    std::optional<ImuModel> truth;
    if (!a->truth.empty()) truth = LoadTruthForComparison(a->truth);
    CompareOptions co;
    co.gyro_bias_repeatability_radps = units::DegphToRadps(a->gyro_rep_degph);
    co.accel_bias_repeatability_mps2 = a->accel_rep_ug * units::kMicroG;
    const Comparison c = Compare(rs, labels, truth, co);
    if (!a->out_json.empty()) WriteFileAtomic(a->out_json, c.ToJson());
    if (!a->out_csv.empty()) WriteFileAtomic(a->out_csv, c.ToCsv());
    outs.Commit();
    if (!a->quiet) fmt::print("{}", c.Table());
  });
}

}  // namespace strapcal::cli
