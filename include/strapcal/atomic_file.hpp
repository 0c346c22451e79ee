#pragma once
/// @file atomic_file.hpp
/// No data loss: output files appear whole or not at all, and an existing
/// file is replaced only when asked. Every output is written to a temporary
/// file beside it, `<name>.tmp.<pid>` (locked while its writer lives), then
/// renamed into place on Commit(); one that is never committed (an error, an
/// exception, SIGINT, SIGHUP, SIGPIPE, SIGTERM) is removed, and one left by a
/// run that was killed (SIGKILL, a power cut) is recognised by its name and
/// its free lock and removed by the next run on the same output.
///
/// A command's outputs go through one OutputSet: declared before the work
/// starts (each checked: a writable directory, not one of the command's
/// inputs, not given twice, not existing unless overwriting), then renamed
/// all together or not at all. Without overwrite the rename is exclusive:
/// of two runs writing the same output, exactly one succeeds. See
/// docs/reliability.md.
#include <cstdio>
#include <string>
#include <string_view>
#include <vector>

namespace strapcal {

/// The largest JSON file strapcal reads (bytes): sessions, priors, results,
/// procedures, Allan outputs. A larger file is refused, not read.
inline constexpr std::size_t kMaxJsonFileBytes = std::size_t{64} << 20;

class AtomicFile {
 public:
  /// Opens `<path>.tmp.<pid>` for writing. Throws Error when `path` cannot be
  /// an output (paths.hpp: CheckOutputPath), and UsageError when it exists and
  /// `overwrite` is false. With an OutputSet open, the file joins it (and
  /// overwrites only when the set does too).
  explicit AtomicFile(std::string path, bool overwrite = true);
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::FILE* stream() { return f_; }
  void Write(std::string_view s);
  /// Flushes and renames onto the target path (exclusively when not
  /// overwriting); with an OutputSet open, hands the file to the set, which
  /// renames it with the others. Throws Error on failure.
  void Commit();
  const std::string& path() const { return path_; }

 private:
  std::string path_, tmp_;
  std::FILE* f_ = nullptr;
  bool overwrite_ = true, committed_ = false;
  int slot_ = -1;
};

/// The outputs of one command, written all or none. While it lives, every
/// AtomicFile (and WriteFileAtomic) joins it; nothing is renamed into place
/// before Commit(). Destroyed without Commit(): every temporary is removed,
/// and the directories it created are removed again when empty.
class OutputSet {
 public:
  /// `overwrite`: replace existing outputs (--force); else each must not exist.
  explicit OutputSet(bool overwrite);
  ~OutputSet();
  OutputSet(const OutputSet&) = delete;
  OutputSet& operator=(const OutputSet&) = delete;

  /// A file the command reads (a directory: every file in it). No output may
  /// be it, not even with overwrite: UsageError naming both.
  void Input(const std::string& path, const std::string& what = "an input");
  /// A file the command will write, checked now: CheckOutputPath, not an
  /// input, not given twice, not existing (a dangling symbolic link counts)
  /// unless overwriting, not being written by another live run unless
  /// overwriting. `what` names it in messages, e.g. "--out".
  void Output(const std::string& path, const std::string& what = "an output");
  /// A directory for outputs: checked (CheckOutputDirectory) and created when
  /// missing; removed again on failure when it is still empty.
  void OutputDirectory(const std::string& path);
  /// A fresh temporary directory `<dir>.tmp.<pid>` beside `dir` for a command
  /// that reads back what it writes (demo): files written in it are final at
  /// once; Commit() moves each into the same place under `dir`.
  std::string StageDirectory(const std::string& dir);
  /// Renames every output into place, all or none: exclusive when not
  /// overwriting (an output that appeared meanwhile fails the set, nothing is
  /// renamed); signals are held until it is done. Throws Error (UsageError for
  /// an output that exists) and leaves no output of this set.
  void Commit();

  /// The set open now in this thread, or nullptr.
  static OutputSet* Current();
  /// Used by AtomicFile: takes over a written temporary (its stream stays open, keeping its lock).
  void Adopt(std::FILE* f, int slot, const std::string& tmp, const std::string& path, bool overwrite);
  bool overwrite() const { return overwrite_; }
  bool InStage(const std::string& path) const;

 private:
  struct Staged {
    std::FILE* f;
    int slot;
    std::string tmp, path;
    bool overwrite;
  };
  struct Declared {
    std::string path, resolved, what;
  };
  void Check(const Declared& d, bool output) const;
  bool overwrite_;
  bool committed_ = false;
  OutputSet* previous_ = nullptr;
  std::vector<Declared> inputs_, outputs_;
  std::vector<Staged> staged_;
  std::vector<std::string> created_dirs_;
  std::vector<int> created_slots_;
  struct Stage {
    std::string dir, tmp;
    int fd, slot;
  };
  std::vector<Stage> stages_;
};

/// Writes `content` to `path` atomically (joins the open OutputSet, if any).
void WriteFileAtomic(const std::string& path, const std::string& content, bool overwrite = true);
/// Reads a whole file of at most `max_bytes`; throws Error naming the file when
/// it cannot be read (CheckInputPath) or is larger.
std::string ReadFile(const std::string& path, std::size_t max_bytes = kMaxJsonFileBytes);
/// Removes every uncommitted temporary file and directory (async-signal-safe).
void RemovePendingTemporaries();
/// Handles SIGINT, SIGHUP, SIGPIPE and SIGTERM alike: the temporaries are
/// removed (the old outputs stay as they were) and the process exits with 128 + the signal.
void InstallSignalCleanup();
/// The temporary name of `path` for process `pid`: `<name>.tmp.<pid>` beside
/// it (a name too long for that is cut and given a hash).
std::string TemporaryName(const std::string& path, long pid);
/// Removes the temporaries of `path` whose writer is gone (their lock is free);
/// returns how many. Called by every AtomicFile and OutputSet on its outputs.
int RemoveStaleTemporaries(const std::string& path);

}  // namespace strapcal
