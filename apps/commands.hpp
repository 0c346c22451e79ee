#pragma once
// Subcommands of the strapcal CLI: each apps/cmd_<name>.cpp defines one
// Add<Name>() that registers its options and its action on the app.
#include <CLI/CLI.hpp>
#include <filesystem>
#include <string>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"

namespace strapcal::cli {

int Main(int argc, char** argv);

/// Declares the files a session (its directory or its session.json) is read
/// from as inputs of `outs`: the session file and its recording, when they
/// can be found (a session that cannot be read fails later, with its reason).
void DeclareSessionInputs(OutputSet& outs, const std::string& session);
/// Declares each of `files` as an input of `outs` (a session directory: its files).
void DeclareInputs(OutputSet& outs, const std::vector<std::string>& files, const std::string& what = "an input");

void AddSimulate(CLI::App& app);
void AddCalibrate(CLI::App& app);
void AddCompare(CLI::App& app);
void AddDemo(CLI::App& app);
void AddAllan(CLI::App& app);
void AddReport(CLI::App& app);
void AddDetect(CLI::App& app);
void AddApply(CLI::App& app);

}  // namespace strapcal::cli
