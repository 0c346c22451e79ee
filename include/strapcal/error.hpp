#pragma once
/// @file error.hpp
/// The one exception type of strapcal, and the exit codes of the CLI.
#include <stdexcept>
#include <string>

namespace strapcal {

/// Exit codes of the `strapcal` command: 0 ok, 1 bad data, 2 bad usage.
enum class ExitCode : int { kOk = 0, kBadData = 1, kBadUsage = 2 };

/// Thrown for bad input data, ill-posed problems and failed calibrations.
/// The message is complete and ready to show to a user; `file`, `line` and
/// `column` locate the problem when it comes from a file (0 when unknown).
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message, ExitCode code = ExitCode::kBadData)
      : std::runtime_error(message), code_(code) {}
  Error(const std::string& file, long line, long column, const std::string& message)
      : std::runtime_error(Locate(file, line, column) + message),
        file_(file), line_(line), column_(column), code_(ExitCode::kBadData) {}

  const std::string& file() const { return file_; }
  long line() const { return line_; }
  long column() const { return column_; }
  ExitCode code() const { return code_; }

 private:
  static std::string Locate(const std::string& file, long line, long column) {
    std::string s;
    s.reserve(file.size() + 32);
    s.append(file);
    if (line > 0) s.append(":").append(std::to_string(line));
    if (column > 0) s.append(":").append(std::to_string(column));
    if (!s.empty()) s.append(": ");
    return s;
  }
  std::string file_;
  long line_ = 0, column_ = 0;
  ExitCode code_;
};

/// Thrown for bad command-line usage (exit code 2).
class UsageError : public Error {
 public:
  explicit UsageError(const std::string& message) : Error(message, ExitCode::kBadUsage) {}
};

}  // namespace strapcal
