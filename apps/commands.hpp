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

/// Counts and seeds do not wrap: "-1" is refused, not read as 2^64 - 1; so is a
/// value beyond `max`. For CLI11 `->check(WholeNumber())`.
/// `min` > 0: a count from `min` (a 1-based index), "0" refused the same way.
inline CLI::Validator WholeNumber(unsigned long long max = 1'000'000'000'000ULL, unsigned long long min = 0) {
  return CLI::Validator(
      [max, min](std::string& s) -> std::string {
        if (s.empty() || s.find_first_not_of("0123456789") != std::string::npos)
          return "expected a whole number >= " + std::to_string(min) + ", found \"" + s.substr(0, 40) + "\"";
        if (s.size() > 19 || std::stoull(s) > max) return "expected a whole number up to " + std::to_string(max) + ", found " + s.substr(0, 40);
        if (std::stoull(s) < min) return "expected a whole number >= " + std::to_string(min) + ", found " + s;
        return {};
      },
      "UINT");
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
