#pragma once
// Options that would do nothing are errors (exit 2), never ignored: each command
// says, for its inputs and method, which of its options apply, and refuses a
// given option that does not, with the reason (docs/reliability.md, class 7).
// "Given" is CLI11's count(): an option left at its default is not given.
#include <CLI/CLI.hpp>
#include <initializer_list>
#include <string>
#include <vector>

#include "strapcal/calibrate.hpp"

namespace strapcal::cli {

/// When `refuse`, the first of `flags` given on `cmd` is refused: UsageError
/// "FLAG: WHY; drop FLAG". `why` says what makes it do nothing here.
void RefuseGiven(const CLI::App& cmd, bool refuse, std::initializer_list<const char*> flags, const std::string& why);
/// The same for a flag that would override what an input states: UsageError
/// "FLAG contradicts WHAT, or drop FLAG" (`what` ends with where to fix it).
void RefuseContradiction(const CLI::App& cmd, bool refuse, std::initializer_list<const char*> flags,
                         const std::string& what);

/// calibrate: the site, detector, reader, iteration, rotation-integration and
/// procedure flags against the input (`session` = the session file or
/// directory the windows come from, "" for detected rests; `own_recording`:
/// the session reads its own recording) and the method of `o`.
void RefuseUnusedCalibrateOptions(const CLI::App& cmd, const CalibrateOptions& o, const std::string& session,
                                  bool own_recording);

}  // namespace strapcal::cli
