// AtomicFile and OutputSet (atomic_file.hpp): temporaries by name, stale ones
// removed, a set of outputs placed all or none.
#include "strapcal/atomic_file.hpp"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "strapcal/error.hpp"
#include "test_util.hpp"

namespace strapcal {
namespace {

namespace fs = std::filesystem;

std::string Slurp(const std::string& f) {
  std::ifstream in(f, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

TEST(AtomicFile, TemporaryNamesFitTheFileSystemAndStaleOnesAreRemoved) {
  const std::string d = test::TempDir("atomic_names");
  EXPECT_EQ(TemporaryName(d + "/r.json", 42), d + "/r.json.tmp.42");
  EXPECT_LE(fs::path(TemporaryName(d + "/" + std::string(250, 'n'), 4194304)).filename().string().size(), 255u);
  // A temporary of a process that is gone (pid 2^22 + 1 is above Linux's default pid_max) is stale.
  std::ofstream(d + "/r.json.tmp.4194305") << "partial";
  std::ofstream(d + "/r.json.tmp." + std::to_string(::getpid())) << "mine";  // this process: live
  std::ofstream(d + "/r.json.tmp.x") << "not a temporary name";
  std::ofstream(d + "/rr.json.tmp.4194305") << "another output's";
  EXPECT_EQ(RemoveStaleTemporaries(d + "/r.json"), 1);
  EXPECT_FALSE(fs::exists(d + "/r.json.tmp.4194305"));
  EXPECT_TRUE(fs::exists(d + "/r.json.tmp." + std::to_string(::getpid())));
  EXPECT_TRUE(fs::exists(d + "/r.json.tmp.x"));
  EXPECT_TRUE(fs::exists(d + "/rr.json.tmp.4194305"));
  fs::remove_all(d);
}

TEST(AtomicFile, AnExclusiveCommitRefusesAFileAnotherWriterPlacedAfterTheOpenAndKeepsIt) {
  // The window between the existence check (at the open) and the placement:
  // without --force the placement itself must be exclusive (link/renameat2),
  // not a rename that replaces what another run wrote meanwhile.
  const std::string d = test::TempDir("atomic_exclusive");
  {
    AtomicFile f(d + "/r.json", false);
    f.Write("mine\n");
    std::ofstream(d + "/r.json") << "another run's\n";
    try {
      f.Commit();
      ADD_FAILURE() << "an exclusive commit replaced a file that appeared after the open";
    } catch (const UsageError& e) {
      EXPECT_EQ(std::string(e.what()), d + "/r.json: exists already; use --force to overwrite it (another run wrote it meanwhile)");
    }
  }
  EXPECT_EQ(Slurp(d + "/r.json"), "another run's\n");
  for (const auto& e : fs::directory_iterator(d)) EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos);
  fs::remove_all(d);
}

TEST(OutputSet, PlacesNothingWhenOneExclusiveOutputAppearedMeanwhile) {
  const std::string d = test::TempDir("atomic_set");
  try {
    OutputSet outs(false);
    outs.Output(d + "/a.json", "--out");
    outs.Output(d + "/b.json", "--json");
    WriteFileAtomic(d + "/a.json", "a\n");
    WriteFileAtomic(d + "/b.json", "b\n");
    EXPECT_FALSE(fs::exists(d + "/a.json")) << "nothing is in place before Commit()";
    std::ofstream(d + "/b.json") << "another run's\n";  // another run wins b.json
    outs.Commit();
    ADD_FAILURE() << "committed over an output that appeared meanwhile";
  } catch (const UsageError& e) {
    EXPECT_EQ(std::string(e.what()), d + "/b.json: exists already; use --force to overwrite it (another run wrote it meanwhile)");
  }
  EXPECT_FALSE(fs::exists(d + "/a.json"));
  EXPECT_EQ(Slurp(d + "/b.json"), "another run's\n");
  for (const auto& e : fs::directory_iterator(d)) EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos);
  fs::remove_all(d);
}

TEST(OutputSet, RefusesAnOutputThatIsAnInputAndTwoOutputsThatAreOneFile) {
  const std::string d = test::TempDir("atomic_inputs");
  std::ofstream(d + "/in.csv") << "x\n";
  OutputSet outs(true);
  outs.Input(d + "/in.csv", "the recording");
  EXPECT_THROW(outs.Output(d + "/./in.csv", "--out"), UsageError);
  outs.Output(d + "/o.json", "--out");
  EXPECT_THROW(outs.Output(d + "/o.json", "--json"), UsageError);
  fs::remove_all(d);
}

TEST(OutputSet, RemovesTheDirectoriesItCreatedWhenNotCommitted) {
  const std::string d = test::TempDir("atomic_dirs");
  {
    OutputSet outs(false);
    outs.OutputDirectory(d + "/a/b");
    EXPECT_TRUE(fs::is_directory(d + "/a/b"));
  }
  EXPECT_FALSE(fs::exists(d + "/a"));
  fs::remove_all(d);
}

}  // namespace
}  // namespace strapcal
