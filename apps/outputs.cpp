// The inputs every command declares to its OutputSet, so that no output can be one of them.
#include "commands.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/session.hpp"

namespace strapcal::cli {

void DeclareSessionInputs(OutputSet& outs, const std::string& session) {
  if (session.empty()) return;
  const std::string file = IsDirectory(session) ? session + "/session.json" : session;
  outs.Input(file, "the session");
  try {
    for (const auto& f : SessionRecordingFiles(session, LoadSession(session))) outs.Input(f, "the recording");
  } catch (const Error&) {
    // Unreadable here: reading it later fails with its reason; imu.csv is the usual name.
    const std::size_t slash = file.rfind('/');
    outs.Input((slash == std::string::npos ? std::string() : file.substr(0, slash + 1)) + "imu.csv", "the recording");
  }
}

void DeclareInputs(OutputSet& outs, const std::vector<std::string>& files, const std::string& what) {
  for (const auto& f : files) {
    if (IsDirectory(f))
      DeclareSessionInputs(outs, f);
    else
      outs.Input(f, what);
  }
}

}  // namespace strapcal::cli
