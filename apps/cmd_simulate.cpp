#include "commands.hpp"

namespace strapcal::cli {
void AddSimulate(CLI::App& app) { app.add_subcommand("simulate", "Simulate an IMU recording with known truth"); }
}  // namespace strapcal::cli
