// The one path check (paths.hpp): each cause is named with the path.
#include "strapcal/paths.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "strapcal/error.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

std::string InputError(const std::string& p, PathKind k = PathKind::kFile) {
  try {
    CheckInputPath(p, k);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
std::string OutputError(const std::string& p) {
  try {
    CheckOutputPath(p);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Paths, NameEachCauseAnInputCannotBeRead) {
  const std::string d = test::TempDir("paths_input");
  std::ofstream(d + "/f.csv") << "x\n";
  std::filesystem::create_symlink(d + "/loop", d + "/loop");
  std::filesystem::create_symlink(d + "/gone", d + "/dangling");
  EXPECT_EQ(InputError(d + "/f.csv"), "");
  EXPECT_EQ(InputError(d + "/missing.csv"), d + "/missing.csv: cannot open the file: No such file or directory");
  EXPECT_EQ(InputError(d + "/no/f.csv"), d + "/no/f.csv: cannot open the file: the directory " + d + "/no does not exist");
  EXPECT_EQ(InputError(d + "/f.csv/x"), d + "/f.csv/x: cannot open the file: " + d + "/f.csv is a file, not a directory");
  EXPECT_EQ(InputError(d), d + ": is a directory; expected a file");
  EXPECT_EQ(InputError(d + "/f.csv", PathKind::kDirectory), d + "/f.csv: is a file; expected a directory");
  EXPECT_EQ(InputError("/dev/zero"), "/dev/zero: is a character device, not a file; give a file or a pipe");
  EXPECT_EQ(InputError(d + "/loop"),
            d + "/loop: cannot open the file: too many levels of symbolic links (a symbolic link loop?)");
  EXPECT_EQ(InputError(d + "/dangling"), d + "/dangling: a symbolic link to " + d + "/gone, which does not exist");
  EXPECT_EQ(InputError(d + "/" + std::string(300, 'a')),
            d + "/" + std::string(300, 'a') + ": a name in the path is 300 bytes long; the file system allows 255");
  std::filesystem::remove_all(d);
}

TEST(Paths, NameEachCauseAnOutputCannotBeWritten) {
  const std::string d = test::TempDir("paths_output");
  std::ofstream(d + "/f") << "x\n";
  EXPECT_EQ(OutputError(d + "/r.json"), "");
  EXPECT_EQ(OutputError(d + "/f"), "") << "an existing file can be replaced (with --force)";
  EXPECT_EQ(OutputError(d), d + ": is a directory; an output is a regular file (give a file name in it)");
  EXPECT_EQ(OutputError(d + "/f/r.json"), d + "/f/r.json: " + d + "/f is a file, not a directory");
  EXPECT_EQ(OutputError(d + "/no/r.json"), d + "/no/r.json: the directory " + d + "/no does not exist");
  EXPECT_EQ(OutputError("/dev/null"), "/dev/null: is a character device; an output is a regular file (written beside it "
                                      "and renamed into place)");
  EXPECT_NE(OutputError(d + "/" + std::string(256, 'r')).find("256 bytes long"), std::string::npos);
  try {
    CheckOutputDirectory(d + "/f");
    ADD_FAILURE() << "a file accepted as a directory";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), d + "/f: is a file; expected a directory");
  }
  std::filesystem::remove_all(d);
}

TEST(Paths, SameFileSeesThroughSymbolicAndHardLinks) {
  const std::string d = test::TempDir("paths_same");
  std::ofstream(d + "/a") << "x\n";
  std::filesystem::create_symlink(d + "/a", d + "/s");
  std::filesystem::create_hard_link(d + "/a", d + "/h");
  std::ofstream(d + "/b") << "x\n";
  EXPECT_TRUE(SameFile(d + "/a", d + "/s"));
  EXPECT_TRUE(SameFile(d + "/a", d + "/h"));
  EXPECT_FALSE(SameFile(d + "/a", d + "/b"));
  EXPECT_EQ(ResolvedPath(d + "/../" + std::filesystem::path(d).filename().string() + "/a"), ResolvedPath(d + "/a"));
  std::filesystem::remove_all(d);
}

}  // namespace
}  // namespace strapcal
