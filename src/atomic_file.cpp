#include "strapcal/atomic_file.hpp"

#include <dirent.h>
#include <fcntl.h>
#include <fmt/format.h>
#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <sys/syscall.h>

#include "strapcal/error.hpp"
#include "strapcal/paths.hpp"

namespace strapcal {
namespace {

// Temporaries to remove on a signal, in a fixed table the handler reads
// without locks or allocation: state 0 free, 1 a file, 2 a directory.
constexpr int kSlots = 256;
struct Slot {
  std::atomic<int> state{0};
  char path[PATH_MAX];
};
Slot g_slots[kSlots];

int Register(const std::string& path, int kind) {
  if (path.size() >= PATH_MAX) return -1;
  for (int i = 0; i < kSlots; ++i) {
    int expected = 0;
    if (g_slots[i].state.compare_exchange_strong(expected, -1)) {
      std::memcpy(g_slots[i].path, path.c_str(), path.size() + 1);
      g_slots[i].state.store(kind);
      return i;
    }
  }
  return -1;  // table full: the temporary is still removed by its owner or the next run
}

void Release(int slot) {
  if (slot >= 0) g_slots[slot].state.store(0);
}

// Per thread: a server running commands in threads gives each its own set.
thread_local OutputSet* g_current = nullptr;

std::string Parent(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}
std::string LastName(const std::string& path) {
  const std::size_t slash = path.rfind('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

// Blocks the signals strapcal handles while outputs are renamed into place.
class HoldSignals {
 public:
  HoldSignals() {
    sigset_t s;
    sigemptyset(&s);
    for (int sig : {SIGINT, SIGHUP, SIGPIPE, SIGTERM}) sigaddset(&s, sig);
    pthread_sigmask(SIG_BLOCK, &s, &old_);
  }
  ~HoldSignals() { pthread_sigmask(SIG_SETMASK, &old_, nullptr); }

 private:
  sigset_t old_;
};

// Renames `from` onto `to`; without `overwrite` only when `to` does not exist
// (a dangling symbolic link included): exclusive, so of two writers one wins.
// Returns 0 or errno.
int Place(const std::string& from, const std::string& to, bool overwrite) {
  if (overwrite) return ::rename(from.c_str(), to.c_str()) == 0 ? 0 : errno;
  if (::link(from.c_str(), to.c_str()) == 0) {
    ::unlink(from.c_str());
    return 0;
  }
  const int err = errno;
  if (err == EEXIST) return err;
  // A file system without hard links: renameat2(RENAME_NOREPLACE).
#ifdef RENAME_NOREPLACE
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return 0;
  return errno;
#else
  return err;
#endif
}

std::string ExistsMessage(const std::string& path) {
  struct stat st;
  const bool dangling = ::lstat(path.c_str(), &st) == 0 && S_ISLNK(st.st_mode) && ::access(path.c_str(), F_OK) != 0;
  return fmt::format("{}: exists already{}; use --force to overwrite it", path,
                     dangling ? " (a symbolic link to a file that does not exist)" : "");
}

// Opens a new temporary for `path`, created exclusively and locked while this process lives.
std::FILE* OpenTemporary(const std::string& path, std::string* tmp) {
  *tmp = TemporaryName(path, ::getpid());
  for (int attempt = 0; attempt < 2; ++attempt) {
    const int fd = ::open(tmp->c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      ::flock(fd, LOCK_EX | LOCK_NB);
      std::FILE* f = ::fdopen(fd, "wb");
      if (!f) {
        ::close(fd);
        ::unlink(tmp->c_str());
        throw Error(fmt::format("{}: cannot write: {}", path, std::strerror(errno)));
      }
      return f;
    }
    if (errno == EEXIST && attempt == 0) {  // our own pid's leftover (a reused pid): not live
      ::unlink(tmp->c_str());
      continue;
    }
    throw Error(fmt::format("{}: cannot write: {}", path, PathErrorCause(*tmp, errno)));
  }
  throw Error(fmt::format("{}: cannot write its temporary file {}", path, *tmp));
}

}  // namespace

std::string TemporaryName(const std::string& path, long pid) {
  const std::string dir = Parent(path), name = LastName(path);
  const std::string suffix = fmt::format(".tmp.{}", pid);
  std::string base = name;
  if (base.size() + suffix.size() > 255) {
    const std::size_t h = std::hash<std::string>{}(name);
    base = fmt::format("{}~{:016x}", name.substr(0, 255 - suffix.size() - 17), h);
  }
  return (path.find('/') == std::string::npos ? "" : dir + "/") + base + suffix;
}

int RemoveStaleTemporaries(const std::string& path) {
  const std::string dir = Parent(path);
  const std::string probe = TemporaryName(path, 0);  // "<base>.tmp.0"
  const std::string prefix = LastName(probe.substr(0, probe.size() - 1));
  DIR* d = ::opendir(dir.c_str());
  if (!d) return 0;
  int removed = 0;
  while (dirent* e = ::readdir(d)) {
    const std::string n = e->d_name;
    if (n.size() <= prefix.size() || n.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = n.substr(prefix.size());
    if (digits.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::strtol(digits.c_str(), nullptr, 10);
    if (pid == ::getpid()) continue;
    // Gone: no process with that pid, and nobody holds its lock.
    if (!(::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH)) continue;
    const std::string full = dir + "/" + n;
    struct stat st;
    if (::lstat(full.c_str(), &st) != 0) continue;
    if (S_ISDIR(st.st_mode)) {  // a demo's stage directory
      const int fd = ::open(full.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
      if (fd < 0) continue;
      const bool free = ::flock(fd, LOCK_EX | LOCK_NB) == 0;
      ::close(fd);
      if (free) {
        std::error_code ec;
        std::filesystem::remove_all(full, ec);
        removed += !ec;
      }
      continue;
    }
    if (!S_ISREG(st.st_mode)) continue;
    const int fd = ::open(full.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) continue;
    const bool free = ::flock(fd, LOCK_EX | LOCK_NB) == 0;
    if (free && ::unlink(full.c_str()) == 0) ++removed;
    ::close(fd);
  }
  ::closedir(d);
  return removed;
}

// --- AtomicFile -------------------------------------------------------------

AtomicFile::AtomicFile(std::string path, bool overwrite) : path_(std::move(path)) {
  OutputSet* set = OutputSet::Current();
  const bool in_stage = set && set->InStage(path_);
  overwrite_ = set && !in_stage ? set->overwrite() && overwrite : overwrite;
  CheckOutputPath(path_);
  if (!overwrite_ && !in_stage && PathExists(path_)) throw UsageError(ExistsMessage(path_));
  // A symbolic link to a file: the file is replaced, not the link (/dev/stdout stays a link).
  struct stat st;
  char real[PATH_MAX];
  if (::lstat(path_.c_str(), &st) == 0 && S_ISLNK(st.st_mode) && ::realpath(path_.c_str(), real) != nullptr) {
    path_ = real;
    CheckOutputPath(path_);
  }
  RemoveStaleTemporaries(path_);
  f_ = OpenTemporary(path_, &tmp_);
  slot_ = Register(tmp_, 1);
}

AtomicFile::~AtomicFile() {
  if (committed_) return;
  if (f_) std::fclose(f_);
  ::unlink(tmp_.c_str());
  Release(slot_);
}

void AtomicFile::Write(std::string_view s) {
  if (std::fwrite(s.data(), 1, s.size(), f_) != s.size())
    throw Error(fmt::format("{}: write failed: {}", path_, PathErrorCause(path_, errno)));
}

void AtomicFile::Commit() {
  if (std::fflush(f_) != 0 || ::fsync(::fileno(f_)) != 0)
    throw Error(fmt::format("{}: write failed: {}", path_, PathErrorCause(path_, errno)));
  OutputSet* set = OutputSet::Current();
  if (set && !set->InStage(path_)) {
    set->Adopt(f_, slot_, tmp_, path_, overwrite_);
    f_ = nullptr;
    committed_ = true;
    return;
  }
  const int err = [&] {
    HoldSignals hold;
    const int e = Place(tmp_, path_, overwrite_ || set);  // in a stage: its own fresh directory
    if (e == 0) {
      Release(slot_);
      slot_ = -1;
    }
    return e;
  }();
  if (err == EEXIST) throw UsageError(ExistsMessage(path_) + " (another run wrote it meanwhile)");
  if (err != 0) throw Error(fmt::format("{}: cannot rename the temporary file into place: {}", path_, PathErrorCause(path_, err)));
  std::fclose(f_);
  f_ = nullptr;
  committed_ = true;
}

void WriteFileAtomic(const std::string& path, const std::string& content, bool overwrite) {
  AtomicFile f(path, overwrite);
  f.Write(content);
  f.Commit();
}

// --- OutputSet --------------------------------------------------------------

OutputSet::OutputSet(bool overwrite) : overwrite_(overwrite), previous_(g_current) { g_current = this; }

OutputSet::~OutputSet() {
  g_current = previous_;
  for (auto& s : staged_) {
    if (s.f) std::fclose(s.f);
    if (!committed_) ::unlink(s.tmp.c_str());
    Release(s.slot);
  }
  for (auto& st : stages_) {
    if (!committed_) {
      std::error_code ec;
      std::filesystem::remove_all(st.tmp, ec);
    }
    ::close(st.fd);
    Release(st.slot);
  }
  if (!committed_)
    for (auto it = created_dirs_.rbegin(); it != created_dirs_.rend(); ++it) ::rmdir(it->c_str());
  for (int s : created_slots_) Release(s);
}

OutputSet* OutputSet::Current() { return g_current; }

bool OutputSet::InStage(const std::string& path) const {
  for (const auto& st : stages_)
    if (path.size() > st.tmp.size() && path.compare(0, st.tmp.size(), st.tmp) == 0 && path[st.tmp.size()] == '/')
      return true;
  return false;
}

void OutputSet::Check(const Declared& d, bool output) const {
  const auto& others = output ? inputs_ : outputs_;
  for (const auto& o : others) {
    const Declared& in = output ? o : d;
    const Declared& out = output ? d : o;
    if (in.resolved == out.resolved || SameFile(in.path, out.path))
      throw UsageError(fmt::format("{} {} is {} {} of this command; refused even with --force (it would destroy it)",
                                   out.what, out.path, in.what, in.path));
  }
  if (output)
    for (const auto& o : outputs_)
      if (o.resolved == d.resolved || SameFile(o.path, d.path))
        throw UsageError(fmt::format("{} {} and {} {} are the same file; give two different files", o.what, o.path,
                                     d.what, d.path));
}

void OutputSet::Input(const std::string& path, const std::string& what) {
  if (path.empty()) return;
  const Declared d{path, ResolvedPath(path), what};
  Check(d, false);
  inputs_.push_back(d);
}

void OutputSet::Output(const std::string& path, const std::string& what) {
  if (path.empty()) return;
  CheckOutputPath(path);
  const Declared d{path, ResolvedPath(path), what};
  Check(d, true);
  RemoveStaleTemporaries(path);
  if (!overwrite_ && PathExists(path)) throw UsageError(ExistsMessage(path));
  outputs_.push_back(d);
}

void OutputSet::OutputDirectory(const std::string& path) {
  CheckOutputDirectory(path);
  if (IsDirectory(path)) return;
  // Create it and every missing ancestor, remembering them to remove on failure.
  std::vector<std::string> missing;
  for (std::string p = path; !p.empty() && p != "." && p != "/" && !PathExists(p); p = Parent(p)) missing.push_back(p);
  for (auto it = missing.rbegin(); it != missing.rend(); ++it) {
    if (::mkdir(it->c_str(), 0777) != 0 && errno != EEXIST)
      throw Error(fmt::format("{}: cannot create the directory: {}", *it, PathErrorCause(*it, errno)));
    created_dirs_.push_back(*it);
    created_slots_.push_back(Register(*it, 2));
  }
}

std::string OutputSet::StageDirectory(const std::string& dir) {
  std::string d = dir;
  while (d.size() > 1 && d.back() == '/') d.pop_back();
  CheckOutputDirectory(d);
  RemoveStaleTemporaries(d);
  const std::string tmp = TemporaryName(d, ::getpid());
  if (::mkdir(tmp.c_str(), 0777) != 0 && !(errno == EEXIST && IsDirectory(tmp)))
    throw Error(fmt::format("{}: cannot create the temporary directory {}: {}", d, tmp, PathErrorCause(tmp, errno)));
  const int fd = ::open(tmp.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd >= 0) ::flock(fd, LOCK_EX | LOCK_NB);
  stages_.push_back({d, tmp, fd, Register(tmp, 3)});
  return tmp;
}

void OutputSet::Adopt(std::FILE* f, int slot, const std::string& tmp, const std::string& path, bool overwrite) {
  staged_.push_back({f, slot, tmp, path, overwrite});
}

void OutputSet::Commit() {
  namespace fs = std::filesystem;
  HoldSignals hold;
  // Exclusive outputs first, by hard link: on a clash, undo those placed so far.
  std::vector<std::string> placed;
  auto undo = [&] {
    for (const auto& p : placed) ::unlink(p.c_str());
  };
  for (const auto& s : staged_) {
    if (s.overwrite) continue;
    const int err = ::link(s.tmp.c_str(), s.path.c_str());
    if (err != 0) {
      const int e = errno;
      undo();
      if (e == EEXIST) throw UsageError(ExistsMessage(s.path) + " (another run wrote it meanwhile)");
      throw Error(fmt::format("{}: cannot put the output into place: {}", s.path, PathErrorCause(s.path, e)));
    }
    placed.push_back(s.path);
  }
  // Stages: the whole directory when it does not exist yet, else file by file.
  for (const auto& st : stages_) {
    if (!PathExists(st.dir)) {
#ifdef RENAME_NOREPLACE
      if (::renameat2(AT_FDCWD, st.tmp.c_str(), AT_FDCWD, st.dir.c_str(), RENAME_NOREPLACE) == 0) {
        placed.push_back(st.dir);
        continue;
      }
#endif
      if (::mkdir(st.dir.c_str(), 0777) != 0 && errno != EEXIST) {
        const int e = errno;
        undo();
        throw Error(fmt::format("{}: cannot create the directory: {}", st.dir, PathErrorCause(st.dir, e)));
      }
    }
    std::error_code ec;
    for (auto it = fs::recursive_directory_iterator(st.tmp, ec); !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
      const std::string rel = it->path().string().substr(st.tmp.size());
      const std::string to = st.dir + rel;
      if (it->is_directory()) {
        if (::mkdir(to.c_str(), 0777) != 0 && errno != EEXIST) ec = std::error_code(errno, std::generic_category());
        continue;
      }
      if (!overwrite_ && PathExists(to)) {
        undo();
        throw UsageError(ExistsMessage(to));
      }
      const int e = Place(it->path().string(), to, overwrite_);
      if (e != 0) {
        undo();
        throw Error(fmt::format("{}: cannot put the output into place: {}", to, PathErrorCause(to, e)));
      }
      if (!overwrite_) placed.push_back(to);
    }
    if (ec) throw Error(fmt::format("{}: cannot move the outputs into place: {}", st.dir, ec.message()));
  }
  // Overwriting outputs: renamed (each rename replaces its file whole).
  for (const auto& s : staged_) {
    if (!s.overwrite) {
      ::unlink(s.tmp.c_str());
      continue;
    }
    if (::rename(s.tmp.c_str(), s.path.c_str()) != 0)
      throw Error(fmt::format("{}: cannot rename the temporary file into place: {}", s.path, PathErrorCause(s.path, errno)));
  }
  committed_ = true;
}

std::string ReadFile(const std::string& path, std::size_t max_bytes) {
  CheckInputPath(path, PathKind::kFile);
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw Error(fmt::format("{}: cannot open: {}", path, PathErrorCause(path, errno)));
  std::string out;
  char buf[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int e = errno;
      ::close(fd);
      throw Error(fmt::format("{}: cannot read: {}", path, PathErrorCause(path, e)));
    }
    if (n == 0) break;
    if (out.size() + static_cast<std::size_t>(n) > max_bytes) {
      ::close(fd);
      throw Error(fmt::format("{}: larger than {} MiB, the most strapcal reads from a JSON file; is it the right file?",
                              path, max_bytes >> 20));
    }
    out.append(buf, static_cast<std::size_t>(n));
  }
  ::close(fd);
  return out;
}

namespace {
// Removes the tree under the open directory `fd` with system calls only
// (getdents64, unlinkat): no allocation, so a signal handler may call it.
void RemoveTreeAt(int fd, int depth) {
  alignas(8) char buf[4096];
  while (true) {
    const long n = ::syscall(SYS_getdents64, fd, buf, sizeof buf);
    if (n <= 0) return;
    bool removed = false;
    for (long off = 0; off < n;) {
      struct Entry {
        unsigned long long ino;
        long long off;
        unsigned short reclen;
        unsigned char type;
        char name[1];
      };
      const auto* e = reinterpret_cast<const Entry*>(buf + off);
      off += e->reclen;
      if (e->name[0] == '.' && (e->name[1] == 0 || (e->name[1] == '.' && e->name[2] == 0))) continue;
      if (e->type == DT_DIR && depth < 8) {
        const int sub = ::openat(fd, e->name, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
        if (sub >= 0) {
          RemoveTreeAt(sub, depth + 1);
          ::close(sub);
        }
        removed |= ::unlinkat(fd, e->name, AT_REMOVEDIR) == 0;
      } else {
        removed |= ::unlinkat(fd, e->name, 0) == 0;
      }
    }
    if (removed) ::lseek(fd, 0, SEEK_SET);  // entries moved: read the directory again
  }
}
}  // namespace

void RemovePendingTemporaries() {
  // From a signal handler: system calls only, on paths stored in advance.
  for (auto& s : g_slots)
    if (s.state.load() == 1) ::unlink(s.path);
  for (auto& s : g_slots)
    if (s.state.load() == 3) {  // a stage directory and everything in it
      const int fd = ::open(s.path, O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC);
      if (fd >= 0) {
        RemoveTreeAt(fd, 0);
        ::close(fd);
      }
      ::rmdir(s.path);
    }
  for (int i = kSlots - 1; i >= 0; --i)  // directories created for outputs, deepest first, when empty
    if (g_slots[i].state.load() == 2) ::rmdir(g_slots[i].path);
}

namespace {
void OnSignal(int sig) {
  RemovePendingTemporaries();
  std::_Exit(128 + sig);
}
}  // namespace

void InstallSignalCleanup() {
  struct sigaction sa {};
  sa.sa_handler = OnSignal;
  sigemptyset(&sa.sa_mask);
  for (int sig : {SIGINT, SIGHUP, SIGPIPE, SIGTERM}) sigaddset(&sa.sa_mask, sig);
  for (int sig : {SIGINT, SIGHUP, SIGPIPE, SIGTERM}) ::sigaction(sig, &sa, nullptr);
}

}  // namespace strapcal
