#pragma once
// Subcommands of the strapcal CLI: each apps/cmd_<name>.cpp defines one
// Add<Name>() that registers its options and its action on the app.
#include <CLI/CLI.hpp>

namespace strapcal::cli {

int Main(int argc, char** argv);

void AddSimulate(CLI::App& app);
void AddCalibrate(CLI::App& app);
void AddCompare(CLI::App& app);
void AddDemo(CLI::App& app);
void AddAllan(CLI::App& app);

}  // namespace strapcal::cli
