#pragma once
// A one-line progress bar on stderr for long commands, drawn only when stderr
// is a terminal (a pipe or a log file gets nothing).
#include <unistd.h>

#include <cstdio>
#include <string>

namespace strapcal::cli {

class ProgressBar {
 public:
  explicit ProgressBar(bool enabled) : enabled_(enabled && ::isatty(STDERR_FILENO)) {}
  /// Draws `fraction` (0..1) with `text` after the bar; redraws only when something changed.
  void Show(double fraction, const std::string& text) {
    if (!enabled_) return;
    const int width = 30, fill = static_cast<int>(fraction * width + 1e-9);
    const std::string line = "[" + std::string(fill, '#') + std::string(width - fill, ' ') + "] " + text;
    if (line == last_) return;
    last_ = line;
    std::fprintf(stderr, "\r%s\033[K", line.c_str());
    std::fflush(stderr);
  }
  /// Ends the line (when something was drawn).
  void Done() {
    if (enabled_ && !last_.empty()) std::fprintf(stderr, "\n");
    last_.clear();
  }

 private:
  bool enabled_;
  std::string last_;
};

}  // namespace strapcal::cli
