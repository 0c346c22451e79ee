#include "strapcal/atomic_file.hpp"

#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <set>
#include <sstream>

#include "strapcal/error.hpp"

namespace strapcal {
namespace {
std::mutex& PendingMutex() {
  static std::mutex m;
  return m;
}
std::set<std::string>& Pending() {
  static std::set<std::string> s;
  return s;
}
}  // namespace

AtomicFile::AtomicFile(std::string path, bool overwrite) : path_(std::move(path)) {
  namespace fs = std::filesystem;
  if (!overwrite && fs::exists(path_))
    throw Error(path_ + ": exists already; use --force to overwrite it");
  tmp_ = path_ + ".tmp." + std::to_string(::getpid());
  f_ = std::fopen(tmp_.c_str(), "wb");
  if (!f_) throw Error(path_ + ": cannot write: " + std::strerror(errno));
  std::lock_guard<std::mutex> lock(PendingMutex());
  Pending().insert(tmp_);
}

AtomicFile::~AtomicFile() {
  if (f_) std::fclose(f_);
  if (!committed_) {
    std::remove(tmp_.c_str());
    std::lock_guard<std::mutex> lock(PendingMutex());
    Pending().erase(tmp_);
  }
}

void AtomicFile::Write(std::string_view s) {
  if (std::fwrite(s.data(), 1, s.size(), f_) != s.size())
    throw Error(path_ + ": write failed: " + std::strerror(errno));
}

void AtomicFile::Commit() {
  const bool flush_failed = std::fflush(f_) != 0;
  const bool close_failed = std::fclose(f_) != 0;
  f_ = nullptr;
  if (flush_failed || close_failed) throw Error(path_ + ": write failed: " + std::strerror(errno));
  if (std::rename(tmp_.c_str(), path_.c_str()) != 0)
    throw Error(path_ + ": cannot rename the temporary file into place: " + std::strerror(errno));
  committed_ = true;
  std::lock_guard<std::mutex> lock(PendingMutex());
  Pending().erase(tmp_);
}

void WriteFileAtomic(const std::string& path, const std::string& content, bool overwrite) {
  AtomicFile f(path, overwrite);
  f.Write(content);
  f.Commit();
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open: " + std::strerror(errno));
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void RemovePendingTemporaries() {
  // Called from a signal handler: no locking, best effort.
  for (const auto& t : Pending()) ::unlink(t.c_str());
}

}  // namespace strapcal
