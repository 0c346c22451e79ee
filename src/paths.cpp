#include "strapcal/paths.hpp"

#include <fmt/format.h>
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>

#include "strapcal/error.hpp"

namespace strapcal {
namespace {

constexpr std::size_t kNameMax = 255;  // NAME_MAX of the file systems strapcal runs on (bytes)

std::string Parent(const std::string& path) {
  std::string p = path;
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  const std::size_t slash = p.rfind('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return p.substr(0, slash);
}

std::string LastName(const std::string& path) {
  std::string p = path;
  while (p.size() > 1 && p.back() == '/') p.pop_back();
  const std::size_t slash = p.rfind('/');
  return slash == std::string::npos ? p : p.substr(slash + 1);
}

// The longest name in the path (bytes).
std::size_t LongestName(const std::string& path) {
  std::size_t longest = 0, run = 0;
  for (char c : path) {
    run = c == '/' ? 0 : run + 1;
    longest = std::max(longest, run);
  }
  return longest;
}

const char* TypeName(mode_t m) {
  if (S_ISDIR(m)) return "a directory";
  if (S_ISCHR(m)) return "a character device";
  if (S_ISBLK(m)) return "a block device";
  if (S_ISFIFO(m)) return "a pipe";
  if (S_ISSOCK(m)) return "a socket";
  if (S_ISLNK(m)) return "a symbolic link";
  return "a file";
}

[[noreturn]] void Fail(const std::string& path, const std::string& cause) {
  throw Error(fmt::format("{}: {}", path.empty() ? "\"\"" : path, cause));
}

}  // namespace

std::string PathErrorCause(const std::string& path, int err) {
  switch (err) {
    case ENAMETOOLONG: {
      const std::size_t longest = LongestName(path);
      if (longest > kNameMax)
        return fmt::format("a name in the path is {} bytes long; the file system allows {}", longest, kNameMax);
      return fmt::format("the path is {} bytes long; the system allows {}", path.size(), PATH_MAX - 1);
    }
    case ELOOP: return "too many levels of symbolic links (a symbolic link loop?)";
    case EACCES: return "permission denied";
    case EROFS: return "the file system is read-only";
    case ENOSPC: return "no space left on the device";
    case EDQUOT: return "the disk quota is exhausted";
    case EISDIR: return "is a directory";
    case ENOENT:
    case ENOTDIR: {
      // Name the first ancestor that is missing or is not a directory.
      std::string p = path;
      std::string child = path;
      while (true) {
        const std::string up = Parent(p);
        if (up == p) break;
        struct stat st;
        if (::stat(up.c_str(), &st) == 0) {
          if (!S_ISDIR(st.st_mode)) return fmt::format("{} is {}, not a directory", up, TypeName(st.st_mode));
          if (child == path) break;
          return fmt::format("the directory {} does not exist", child);
        }
        child = up;
        p = up;
      }
      return err == ENOENT ? "no such file or directory" : "a component of the path is not a directory";
    }
    default: return std::strerror(err);
  }
}

bool PathExists(const std::string& path) {
  struct stat st;
  return ::lstat(path.c_str(), &st) == 0;
}

bool IsDirectory(const std::string& path) {
  struct stat st;
  return ::stat(path.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

bool SameFile(const std::string& a, const std::string& b) {
  struct stat sa, sb;
  return ::stat(a.c_str(), &sa) == 0 && ::stat(b.c_str(), &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

std::string ResolvedPath(const std::string& path) {
  char buf[PATH_MAX];
  const std::string dir = Parent(path);
  if (::realpath(dir.c_str(), buf) == nullptr) return path;
  const std::string name = LastName(path);
  const std::string d(buf);
  if (name == "." || name == "..") {
    if (::realpath(path.c_str(), buf) != nullptr) return buf;
    return path;
  }
  return d == "/" ? "/" + name : d + "/" + name;
}

void CheckInputPath(const std::string& path, PathKind kind, const std::string& expected) {
  const std::string hint = expected.empty() ? "" : " (expected " + expected + ")";
  if (path.empty()) Fail(path, "an empty path; expected a file name");
  if (LongestName(path) > kNameMax) Fail(path, PathErrorCause(path, ENAMETOOLONG));
  struct stat st;
  if (::stat(path.c_str(), &st) != 0) {
    const int err = errno;
    struct stat lst;
    if (err == ENOENT && ::lstat(path.c_str(), &lst) == 0 && S_ISLNK(lst.st_mode)) {
      char target[PATH_MAX] = {};
      const ssize_t n = ::readlink(path.c_str(), target, sizeof target - 1);
      Fail(path, fmt::format("a symbolic link to {}, which does not exist", n > 0 ? std::string(target, n) : "?"));
    }
    const std::string cause = PathErrorCause(path, err);
    Fail(path, "cannot open the file: " + (cause == "no such file or directory" ? "No such file or directory" : cause) + hint);
  }
  const bool dir = S_ISDIR(st.st_mode);
  if (kind == PathKind::kFile && dir) Fail(path, "is a directory; expected a file");
  if (kind == PathKind::kDirectory && !dir) Fail(path, fmt::format("is {}; expected a directory", TypeName(st.st_mode)));
  if (!dir && !S_ISREG(st.st_mode) && !S_ISFIFO(st.st_mode))
    Fail(path, fmt::format("is {}, not a file; give a file or a pipe", TypeName(st.st_mode)));
  if (::access(path.c_str(), dir ? (R_OK | X_OK) : R_OK) != 0)
    Fail(path, "cannot open the file: " + PathErrorCause(path, errno));
}

void CheckOutputPath(const std::string& path) {
  if (path.empty()) Fail(path, "an empty path; expected a file name");
  const std::string name = LastName(path);
  if (name == "." || name == ".." || path.back() == '/') Fail(path, "names a directory; expected a file name");
  if (LongestName(path) > kNameMax) Fail(path, PathErrorCause(path, ENAMETOOLONG));
  if (path.size() >= PATH_MAX) Fail(path, PathErrorCause(path, ENAMETOOLONG));
  struct stat st;
  if (::lstat(path.c_str(), &st) == 0) {
    if (S_ISLNK(st.st_mode)) {
      struct stat target;
      if (::stat(path.c_str(), &target) == 0 && !S_ISREG(target.st_mode))
        Fail(path, fmt::format("a symbolic link to {}; an output is a regular file", TypeName(target.st_mode)));
    } else if (!S_ISREG(st.st_mode)) {
      Fail(path, fmt::format("is {}; an output is a regular file{}", TypeName(st.st_mode),
                             S_ISDIR(st.st_mode) ? " (give a file name in it)" : " (written beside it and renamed into place)"));
    }
  } else if (errno != ENOENT) {
    Fail(path, PathErrorCause(path, errno));
  }
  const std::string dir = Parent(path);
  struct stat ds;
  if (::stat(dir.c_str(), &ds) != 0) {
    const int err = errno;
    if (err == ENOENT && PathErrorCause(dir, err) == "no such file or directory")
      Fail(path, fmt::format("the directory {} does not exist", dir));
    Fail(path, PathErrorCause(dir, err));
  }
  if (!S_ISDIR(ds.st_mode)) Fail(path, fmt::format("{} is {}, not a directory", dir, TypeName(ds.st_mode)));
  if (::access(dir.c_str(), W_OK | X_OK) != 0)
    Fail(path, fmt::format("cannot write in the directory {}: {}", dir, PathErrorCause(dir, errno)));
}

void CheckOutputDirectory(const std::string& path) {
  if (path.empty()) Fail(path, "an empty path; expected a directory name");
  if (LongestName(path) > kNameMax) Fail(path, PathErrorCause(path, ENAMETOOLONG));
  struct stat st;
  if (::stat(path.c_str(), &st) == 0) {
    if (!S_ISDIR(st.st_mode)) Fail(path, fmt::format("is {}; expected a directory", TypeName(st.st_mode)));
    if (::access(path.c_str(), W_OK | X_OK) != 0) Fail(path, fmt::format("cannot write in it: {}", PathErrorCause(path, errno)));
    return;
  }
  const int err = errno;
  struct stat lst;
  if (err == ENOENT && ::lstat(path.c_str(), &lst) == 0)
    Fail(path, "a symbolic link to a directory that does not exist");
  if (err != ENOENT) Fail(path, PathErrorCause(path, err));
  // Missing: its nearest existing ancestor must be a writable directory.
  std::string up = Parent(path);
  while (::stat(up.c_str(), &st) != 0) {
    if (errno != ENOENT) Fail(path, PathErrorCause(up, errno));
    const std::string next = Parent(up);
    if (next == up) break;
    up = next;
  }
  if (!S_ISDIR(st.st_mode)) Fail(path, fmt::format("{} is {}, not a directory", up, TypeName(st.st_mode)));
  if (::access(up.c_str(), W_OK | X_OK) != 0)
    Fail(path, fmt::format("cannot create it in {}: {}", up, PathErrorCause(up, errno)));
}

}  // namespace strapcal
