#include <csignal>
#include <cstdio>
#include <fmt/format.h>

#include "commands.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"

namespace strapcal::cli {
int Main(int argc, char** argv) {
  InstallSignalCleanup();
  CLI::App app{"strapcal: calibration of strapdown IMUs (FOG, quartz, MEMS)", "strapcal"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "strapcal 0.1.0");
  AddSimulate(app);
  AddCalibrate(app);
  AddCompare(app);
  AddDemo(app);
  AddAllan(app);
  AddReport(app);
  AddDetect(app);
  AddApply(app);
  AddServe(app);
  AddSimulateLive(app);
  AddBatch(app);
  std::string sub = "strapcal";
  try {
    app.parse(argc, argv);
    return 0;
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    for (auto* s : app.get_subcommands()) sub = "strapcal " + s->get_name();
    std::fprintf(stderr, "%s: %s\n", sub.c_str(), ForTerminal(e.what(), 1000 - sub.size() - 5).c_str());
    return static_cast<int>(ExitCode::kBadUsage);
  } catch (const Error& e) {
    for (auto* s : app.get_subcommands()) sub = "strapcal " + s->get_name();
    std::fprintf(stderr, "%s: %s\n", sub.c_str(), ForTerminal(e.what(), 1000 - sub.size() - 5).c_str());
    return static_cast<int>(e.code());
  } catch (const std::exception& e) {
    for (auto* s : app.get_subcommands()) sub = "strapcal " + s->get_name();
    std::fprintf(stderr, "%s: internal error: %s\n", sub.c_str(), ForTerminal(e.what(), 1000 - sub.size() - 21).c_str());
    return 3;
  }
}

}  // namespace strapcal::cli
