#pragma once
/// @file paths.hpp
/// The file system is an input too: every path strapcal reads or writes is
/// checked here, in one place, and a path that cannot be used is an Error
/// naming the path and the cause (a missing directory, a name longer than the
/// file system allows, a symbolic-link loop, permission denied, a directory
/// where a file is expected or a file where a directory is expected, a device
/// where a file is expected). Nothing here throws std::filesystem_error.
/// See docs/paths.md.
#include <string>

namespace strapcal {

/// What an input path must name.
enum class PathKind {
  kFile,             ///< a regular file, or a pipe (`<(zcat log.gz)`); not a directory or a device
  kDirectory,        ///< a directory that can be listed
  kFileOrDirectory,  ///< either (a session: its directory or its session.json)
};

/// Throws Error "PATH: CAUSE" unless `path` can be read as `kind`; `expected`
/// (e.g. "a session directory or a recording file") is added to a missing path's message.
void CheckInputPath(const std::string& path, PathKind kind = PathKind::kFile, const std::string& expected = "");

/// Throws Error unless a file can be created (or replaced) at `path`: its
/// directory exists, is a directory and can be written; its name fits the file
/// system (255 bytes); `path` is not a directory, a device, a pipe or a socket
/// (an output is a regular file, written beside it and renamed into place).
void CheckOutputPath(const std::string& path);

/// Throws Error unless `path` is a directory or can be created as one: an
/// existing file there is refused ("is a file; expected a directory").
void CheckOutputDirectory(const std::string& path);

/// The cause of a failed system call on `path` with errno `err`, in words, e.g.
/// "the directory /a/b does not exist", "/a/r.json is a file, not a directory",
/// "too many levels of symbolic links (a symbolic link loop?)", "a name in the
/// path is 300 bytes long; the file system allows 255".
std::string PathErrorCause(const std::string& path, int err);

/// True when an entry exists at `path`, a dangling symbolic link included (lstat).
bool PathExists(const std::string& path);
/// True when `path` is a directory (following links); false on any error.
bool IsDirectory(const std::string& path);
/// True when `a` and `b` exist and are the same file (device and inode: hard
/// links and symbolic links to it included).
bool SameFile(const std::string& a, const std::string& b);
/// `path` made absolute with its directory resolved (symbolic links, "..")
/// and its last name kept; `path` itself when its directory does not exist.
std::string ResolvedPath(const std::string& path);

}  // namespace strapcal
