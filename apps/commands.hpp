#pragma once
// Subcommands of the strapcal CLI: each apps/cmd_<name>.cpp defines one
// Add<Name>() that registers its options and its action on the app.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>

#include "strapcal/error.hpp"

namespace strapcal::cli {

int Main(int argc, char** argv);

/// No data loss: an existing output file is kept unless --force was given.
inline void RefuseExisting(const std::string& path, bool force) {
  if (!force && !path.empty() && std::filesystem::exists(path))
    throw UsageError(path + ": exists already; use --force to overwrite it");
}

void AddSimulate(CLI::App& app);
void AddCalibrate(CLI::App& app);
void AddCompare(CLI::App& app);
void AddDemo(CLI::App& app);
void AddAllan(CLI::App& app);
void AddReport(CLI::App& app);
void AddDetect(CLI::App& app);
void AddApply(CLI::App& app);
void AddServe(CLI::App& app);
void AddSimulateLive(CLI::App& app);
void AddBatch(CLI::App& app);

}  // namespace strapcal::cli
