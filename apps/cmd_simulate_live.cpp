// strapcal simulate-live: the simulator as a live IMU on a pseudo-terminal (LiveSimulator,
// field_session.hpp), for `strapcal serve --device` and anything else that reads a serial port.
// The operator's hand is stdin: "place N" moves the unit to position N (1-based) of the
// procedure, "pause"/"resume" stop and restart the stream, "quit" (or end of input) ends.
#include <unistd.h>

#include <cstdio>
#include <fmt/format.h>
#include <iostream>
#include <memory>
#include <sstream>

#include "commands.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/field_session.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/simulator.hpp"

namespace strapcal::cli {
namespace {

struct Args {
  std::string imu = "nav-fog", procedure = "best6", truth;
  std::uint64_t seed = 1;
  double speed = 1, rate = 200, latitude = 43.88, height = 220, placement = 0.5;
  std::optional<double> gravity;
  int start_run = 0;
};

void Run(const Args& a) {
  const Site site = Site::At(a.latitude, a.height, a.gravity);
  const Procedure proc = ResolveProcedure(a.procedure, a.latitude);
  const ImuPreset imu = MakeImuPreset(a.imu, a.seed);
  const std::vector<Eigen::Matrix3d> att = StaticAttitudes(proc);
  if (a.start_run < 0 || a.start_run > static_cast<int>(att.size()))
    throw UsageError(fmt::format("invalid option: start-run = {}; expected 0 to {}", a.start_run, att.size()));
  PseudoTerminal pty = OpenPseudoTerminal();
  LiveSimulatorOptions o;
  o.truth_path = a.truth;
  o.truth_procedure = proc.name;
  o.seed = a.seed;
  o.speed = a.speed;
  o.rate_hz = a.rate;
  o.placement_error_deg = a.placement;
  LiveSimulator sim(imu, att, site, o, pty.master, a.start_run);
  std::printf("device: %s\n", pty.slave_name.c_str());
  std::fflush(stdout);
  for (std::string line; std::getline(std::cin, line);) {
    std::istringstream in(line);
    std::string cmd;
    in >> cmd;
    if (cmd == "place") {
      int n = 0;
      if (!(in >> n) || n < 1 || n > static_cast<int>(att.size())) {
        std::fprintf(stderr, "simulate-live: expected \"place N\" with N from 1 to %zu\n", att.size());
        continue;
      }
      sim.Place(n - 1);
      std::printf("placed %d\n", n);
    } else if (cmd == "pause" || cmd == "resume") {
      sim.Pause(cmd == "pause");
      std::printf("%s\n", cmd == "pause" ? "paused" : "resumed");
    } else if (cmd == "quit") {
      break;
    } else if (!cmd.empty()) {
      std::fprintf(stderr, "simulate-live: unknown command \"%s\"; expected place N, pause, resume, quit\n", cmd.c_str());
    }
    std::fflush(stdout);
  }
  sim.Stop();
  ::close(pty.master);
  ::close(pty.slave);
}

}  // namespace

void AddSimulateLive(CLI::App& app) {
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "simulate-live", "The simulator as a live IMU on a pseudo-terminal (prints its device; stdin: place N, pause, resume, quit)");
  cmd->add_option("--imu,-i", a->imu, "IMU preset: paper-fog, nav-fog, tactical-fog, mems")->capture_default_str();
  cmd->add_option("--procedure,-p", a->procedure, "Procedure whose positions \"place N\" sets")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Random seed")->capture_default_str();
  cmd->add_option("--speed", a->speed, "Simulated seconds per second")->capture_default_str();
  cmd->add_option("--rate", a->rate, "Output rate (Hz)")->capture_default_str();
  cmd->add_option("--latitude", a->latitude, "Geodetic latitude (deg)")->capture_default_str();
  cmd->add_option("--height", a->height, "Height above the ellipsoid (m)")->capture_default_str();
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of WGS-84 normal gravity");
  cmd->add_option("--placement-error-deg", a->placement, "1-sigma placement error per axis (deg)")->capture_default_str();
  cmd->add_option("--start-run", a->start_run, "Start as if placed at position N already (0: resting, as unpacked)")
      ->capture_default_str();
  cmd->add_option("--truth", a->truth, "Write the simulated unit's truth.json here, rewritten every second and at quit: its "
                  "session_bias is the turn-on bias plus the mean drift (bias instability, random walk) over the "
                  "samples at placed positions so far");
  cmd->callback([a] { Run(*a); });
}

}  // namespace strapcal::cli
