#pragma once
/// @file atomic_file.hpp
/// Output files that appear whole or not at all: written to a temporary
/// file beside the target, then renamed over it on Commit(). A file that
/// is never committed (error, exception, SIGINT) is removed.
#include <cstdio>
#include <string>
#include <string_view>

namespace strapcal {

class AtomicFile {
 public:
  /// Opens `<path>.tmp.<pid>` for writing. Throws Error when the directory
  /// is missing or not writable, or when `path` exists and `overwrite` is false.
  explicit AtomicFile(std::string path, bool overwrite = true);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::FILE* stream() { return f_; }
  void Write(std::string_view s);
  /// Flushes, closes and renames onto the target path. Throws Error on failure.
  void Commit();
  const std::string& path() const { return path_; }

 private:
  std::string path_, tmp_;
  std::FILE* f_ = nullptr;
  bool committed_ = false;
};

/// Writes `content` to `path` atomically.
void WriteFileAtomic(const std::string& path, const std::string& content, bool overwrite = true);
/// Reads a whole file; throws Error naming the file when it cannot be read.
std::string ReadFile(const std::string& path);
/// Removes every uncommitted temporary file (called on SIGINT).
void RemovePendingTemporaries();

}  // namespace strapcal
