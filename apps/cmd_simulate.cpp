// strapcal simulate: a recording with known truth (imu.csv, truth.json, session.json).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <vector>
#include <fmt/format.h>

#include "commands.hpp"
#include "unused_options.hpp"
#include "strapcal/error.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {

namespace {

// --lever-arms-mm: "typical" (the preset's) or nine numbers (mm), three per accelerometer.
Eigen::Matrix3d ParseLeverArmsMm(const std::string& text, const std::string& imu) {
  if (text == "typical") {
    if (std::filesystem::exists(imu))
      throw UsageError("--lever-arms-mm typical: " + imu + " is a parameter file, not a preset with typical lever arms; "
                       "give the nine values (mm) instead");
    return TypicalAccelLeverArms(imu);
  }
  std::vector<double> v;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    const std::string item = text.substr(pos, comma - pos);
    char* end = nullptr;
    const double x = std::strtod(item.c_str(), &end);
    if (item.empty() || end != item.c_str() + item.size() || !std::isfinite(x))
      throw UsageError(fmt::format("--lever-arms-mm: item {} is \"{}\"; expected a number (mm), or the word typical",
                                   v.size() + 1, item));
    v.push_back(x);
    pos = comma + 1;
  }
  if (v.size() != 9)
    throw UsageError(fmt::format("--lever-arms-mm: {} numbers; expected 9 (x, y, z of accelerometers x, y and z, mm), "
                                 "or the word typical",
                                 v.size()));
  Eigen::Matrix3d m;
  for (int i = 0; i < 9; ++i) m(i % 3, i / 3) = v[static_cast<std::size_t>(i)] * 1e-3;
  return m;
}

}  // namespace

void AddSimulate(CLI::App& app) {
  auto* cmd = app.add_subcommand("simulate", "Simulate an IMU recording with known truth");
  struct Args {
    std::string procedure = "best6", imu = "paper-fog", out, output = "rates";
    std::uint64_t seed = 1;
    double latitude = 43.88, height = 220, dwell = 300, rate = 200, placement = 5.0 / 3600.0;
    double turn_rate = 10, turns = 5, max_size_gb = 20;
    std::optional<double> gravity, temperature_c;
    std::string temperature_profile = "none";
    std::optional<std::uint64_t> unit_seed;
    double ramp_c_per_min = 0.5;
    bool temperature = false, quiet = false, force = false;
    std::string lever_arms_mm;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--procedure,-p", a->procedure,
                  "Preset (classic6, best6, paper-table3, cube24, paper24, tilted12, polar6, rate, sys19, "
                  "hand-sequence, ferraris, multi-pose, six-rest) or a JSON file")
      ->capture_default_str();
  cmd->add_option("--imu,-i", a->imu, "IMU preset (paper-fog, nav-fog, tactical-fog, mems, consumer) or a JSON parameter file")
      ->capture_default_str();
  cmd->add_option("--seed", a->seed, "Random seed: the same seed gives the same bytes")
      ->check(WholeNumber(~0ULL))
      ->capture_default_str();
  cmd->add_option("--unit-seed", a->unit_seed,
                  "Seed of the IMU preset's drawn parameters (default --seed): sessions of one unit (at several "
                  "temperatures) share it and differ in --seed")
      ->check(WholeNumber(~0ULL));
  cmd->add_option("--latitude", a->latitude, "Geodetic latitude (deg)")->capture_default_str();
  cmd->add_option("--height", a->height, "Height above the ellipsoid (m)")->capture_default_str();
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of WGS-84 normal gravity");
  cmd->add_option("--dwell", a->dwell, "Static dwell per position (s)")->capture_default_str();
  cmd->add_option("--rate", a->rate, "Output rate (Hz)")->capture_default_str();
  cmd->add_option("--placement-error-deg", a->placement, "1-sigma placement error per axis and position (deg)")
      ->capture_default_str();
  cmd->add_option("--turn-rate-deg-s", a->turn_rate, "Table rate of the rate procedure (deg/s)")->capture_default_str();
  cmd->add_option("--turns", a->turns, "Whole turns per run of the rate procedure")->capture_default_str();
  cmd->add_option("--output", a->output,
                  "rates: instantaneous outputs t,gx..az (counts); increments: their integral over each sample "
                  "interval t,dtheta_x..dv_z (counts*s), as a pulse-output FOG gives")
      ->check(CLI::IsMember({"rates", "increments"}))
      ->capture_default_str();
  cmd->add_option("--max-size-gb", a->max_size_gb,
                  "Refuse to start when imu.csv would be larger than this (GB, estimated from the procedure)")
      ->capture_default_str();
  cmd->add_flag("--temperature", a->temperature, "Add a temp_c column (deg C)");
  cmd->add_option("--temperature-profile", a->temperature_profile,
                  "none: no temperature terms; constant or soak: the unit at --temperature-c; ramp: from "
                  "--temperature-c at --ramp-c-per-min; cycle: that ramp to the middle of the session and back. Not none: the IMU's temperature terms apply and temp_c is written")
      ->check(CLI::IsMember({"none", "constant", "soak", "ramp", "cycle"}))
      ->capture_default_str();
  cmd->add_option("--temperature-c", a->temperature_c,
                  "Temperature of the profile (deg C): constant, soak (required), ramp start; default 25");
  cmd->add_option("--ramp-c-per-min", a->ramp_c_per_min, "Ramp rate of --temperature-profile ramp or cycle (deg C per min)")
      ->capture_default_str();
  cmd->add_option("--lever-arms-mm", a->lever_arms_mm,
                  "Inner lever arms (size effect): each accelerometer senses the specific force at its own place. "
                  "'typical' (the --imu preset's, docs/simulator.md#lever-arms) or nine numbers x1,y1,z1,x2,y2,z2,x3,y3,z3: "
                  "the positions of accelerometers x, y, z from the navigation point, body frame (mm). Default: none");
  cmd->add_flag("--quiet,-q", a->quiet, "Print nothing on success");
  cmd->add_flag("--force", a->force, "Overwrite an existing session in the output directory");
  cmd->add_option("--out,-o", a->out, "Output directory")->required();
  cmd->callback([a, cmd] {
    RefuseGiven(*cmd, a->procedure != "rate", {"--turns", "--turn-rate-deg-s"},
                "it sets the rate procedure's turns; --procedure " + a->procedure + " has its own motions");
    RefuseGiven(*cmd, a->temperature_profile == "none", {"--temperature-c", "--ramp-c-per-min"},
                "it sets the temperature profile; give --temperature-profile constant, soak or ramp");
    RefuseGiven(*cmd, a->temperature_profile != "ramp" && a->temperature_profile != "cycle", {"--ramp-c-per-min"},
                "it sets the ramp rate; --temperature-profile " + a->temperature_profile + " holds one temperature");
    RefuseGiven(*cmd, a->temperature_profile != "none", {"--temperature"},
                "--temperature-profile " + a->temperature_profile + " writes the temp_c column itself");
    if (a->temperature_profile == "soak" && !a->temperature_c)
      throw UsageError("--temperature-profile soak needs --temperature-c (deg C): the chamber temperature of this session");
    const auto t0 = std::chrono::steady_clock::now();
    OutputSet outs(a->force);
    if (a->procedure.find(".json") != std::string::npos) outs.Input(a->procedure, "--procedure");
    if (PathExists(a->imu)) outs.Input(a->imu, "--imu");
    outs.OutputDirectory(a->out);
    for (const char* f : {"/imu.csv", "/truth.json", "/session.json"}) outs.Output(a->out + f, "--out");
    const Site site = Site::At(a->latitude, a->height, a->gravity);
    Procedure proc;
    if (!(a->turns > 0) || !std::isfinite(a->turns))
      throw UsageError(fmt::format("invalid option: turns = {} (1); expected a finite number > 0", a->turns));
    if (!(std::abs(a->turn_rate) > 0) || !(std::abs(a->turn_rate) <= kMaxTableRateDegS))
      throw UsageError(fmt::format("invalid option: turn rate = {:g} (deg/s); expected non-zero, at most {:g} in magnitude",
                                   a->turn_rate, kMaxTableRateDegS));
    if (!(a->max_size_gb > 0)) throw UsageError(fmt::format("invalid option: max size = {} (GB); expected > 0", a->max_size_gb));
    if (a->procedure == "rate")
      proc = ProcedurePreset("rate", a->latitude, units::DegToRad(a->turn_rate), a->turns);
    else
      proc = ResolveProcedure(a->procedure, a->latitude);
    // --dwell sets the rests that have no duration of their own; where every rest has one, it would do nothing.
    if (cmd->count("--dwell") > 0 &&
        std::none_of(proc.steps.begin(), proc.steps.end(), [](const ProcedureStep& st) {
          return st.kind == ProcedureStep::Kind::kStatic && !(st.duration_s > 0);
        }))
      throw UsageError(fmt::format("--dwell has no effect on procedure {}: each of its rests has its own duration "
                                   "(duration_s); drop --dwell, or give a procedure JSON file with the durations you "
                                   "want", a->procedure));
    ImuPreset imu;
    if (std::filesystem::exists(a->imu) && !std::filesystem::is_directory(a->imu)) {
      if (a->unit_seed)
        throw UsageError("--unit-seed has no effect here: it draws a preset's parameters; " + a->imu +
                         " gives them; drop --unit-seed");
      imu = LoadImuPresetFile(a->imu);
    } else {
      imu = MakeImuPreset(a->imu, a->unit_seed.value_or(a->seed));
    }
    SimulationOptions opt;
    opt.seed = a->seed;
    opt.dwell_s = a->dwell;
    opt.rate_hz = a->rate;
    opt.placement_error_deg = a->placement;
    opt.temperature = a->temperature;
    opt.temperature_profile = ParseTemperatureProfile(a->temperature_profile);
    if (a->temperature_c) opt.temperature_c = *a->temperature_c;
    opt.ramp_c_per_min = a->ramp_c_per_min;
    opt.output = ParseSampleOutput(a->output);
    if (!a->lever_arms_mm.empty()) opt.accel_lever_arms_m = ParseLeverArmsMm(a->lever_arms_mm, a->imu);
    if (const std::string err = opt.Validate(); !err.empty()) throw UsageError(err);
    for (const auto& st : proc.steps)  // a step's own duration, like --dwell, must hold samples
      if (st.kind == ProcedureStep::Kind::kStatic && st.duration_s > 0 && st.duration_s * opt.rate_hz < 2)
        throw UsageError(fmt::format("{}: step \"{}\" lasts {:g} s, fewer than 2 samples at {:g} Hz; give it a longer "
                                     "duration_s or a higher --rate", a->procedure, st.label, st.duration_s, opt.rate_hz));
    // The size before the work: about 80 bytes a line (8 numbers).
    const double seconds = EstimatedDuration(proc, opt), gb = seconds * opt.rate_hz * 80 / 1e9;
    if (!(gb <= a->max_size_gb))
      throw UsageError(fmt::format("{}/imu.csv would be about {:.3g} GB ({:.3g} s at {:g} Hz), more than --max-size-gb {:g}; "
                                   "give a shorter --dwell, fewer --turns or a lower --rate, or raise --max-size-gb",
                                   a->out, gb, seconds, opt.rate_hz, a->max_size_gb));
    const Session s = SimulateToDirectory(imu, proc, site, opt, a->out);
    outs.Commit();
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!a->quiet) {
      const double duration = s.positions.empty() && s.rotations.empty()
                                  ? 0.0
                                  : std::max(s.positions.empty() ? 0.0 : s.positions.back().end_s,
                                             s.rotations.empty() ? 0.0 : s.rotations.back().end_s);
      fmt::print("simulate: {} on {} at {:.4f} deg, {:.0f} m (g {:.6f} m/s^2), {} positions, {} rotations, "
                 "{:.0f} s at {:g} Hz ({}), seed {} -> {}/{{imu.csv,truth.json,session.json}} in {:.2f} s\n",
                 imu.truth.name, proc.name, site.latitude_deg, site.height_m, site.gravity_mps2, s.positions.size(),
                 s.rotations.size(), duration, s.sample_rate_hz, a->output, a->seed, a->out, secs);
    }
  });
}

}  // namespace strapcal::cli
