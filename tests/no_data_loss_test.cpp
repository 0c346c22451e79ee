// No data loss: outputs appear whole or not at all. SIGINT during a long
// `strapcal simulate` leaves neither a partial imu.csv nor a temporary file,
// and an existing imu.csv being overwritten with --force is kept intact.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "test_util.hpp"

namespace {

namespace fs = std::filesystem;

bool HasTemporary(const std::string& dir) {
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp.") != std::string::npos) return true;
  return false;
}

// Starts `strapcal simulate` on a long cube24 run, waits until it is writing
// imu.csv (its temporary exists, and at least 0.3 s), sends SIGINT and
// returns the exit status.
int InterruptLongSimulate(const std::string& dir, bool force, int sig = SIGINT) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int devnull = ::open("/dev/null", O_WRONLY);
    ::dup2(devnull, 1);
    ::dup2(devnull, 2);
    if (force)
      ::execl(STRAPCAL_CLI, STRAPCAL_CLI, "simulate", "--dwell", "3000", "--procedure", "cube24", "--rate", "1000",
              "--force", "--out", dir.c_str(), static_cast<char*>(nullptr));
    else
      ::execl(STRAPCAL_CLI, STRAPCAL_CLI, "simulate", "--dwell", "3000", "--procedure", "cube24", "--rate", "1000",
              "--out", dir.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  while (!HasTemporary(dir) && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(30))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ::kill(pid, sig);
  int status = 0;
  ::waitpid(pid, &status, 0);
  return status;
}

std::string Slurp(const std::string& f) {
  std::ifstream in(f, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace

TEST(NoDataLoss, SigintDuringALongSimulateLeavesNoPartialImuCsvAndNoTemporaryFile) {
  const std::string dir = strapcal::test::TempDir("sigint_simulate");
  const int status = InterruptLongSimulate(dir, false);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 130);
  EXPECT_FALSE(fs::exists(dir + "/imu.csv"));
  EXPECT_FALSE(HasTemporary(dir));
  fs::remove_all(dir);
}

TEST(NoDataLoss, SigintDuringAForcedOverwriteKeepsTheOldImuCsvByteForByte) {
  const std::string dir = strapcal::test::TempDir("sigint_overwrite");
  const std::string old = "t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n";
  std::ofstream(dir + "/imu.csv") << old;
  const int status = InterruptLongSimulate(dir, true);
  ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << WTERMSIG(status);
  EXPECT_EQ(WEXITSTATUS(status), 130);
  EXPECT_EQ(Slurp(dir + "/imu.csv"), old);
  EXPECT_FALSE(HasTemporary(dir));
  fs::remove_all(dir);
}

// Issue 18, class 6: SIGHUP, SIGTERM and SIGPIPE are handled like SIGINT.
TEST(NoDataLoss, SighupSigtermAndSigpipeExitWith128PlusTheSignalAndKeepTheOldOutput) {
  for (int sig : {SIGHUP, SIGTERM, SIGPIPE}) {
    SCOPED_TRACE(::strsignal(sig));
    const std::string dir = strapcal::test::TempDir("signal_" + std::to_string(sig));
    const std::string old = "t,gx,gy,gz,ax,ay,az\n0,1,2,3,4,5,6\n";
    std::ofstream(dir + "/imu.csv") << old;
    const int status = InterruptLongSimulate(dir, true, sig);
    ASSERT_TRUE(WIFEXITED(status)) << "killed by signal " << WTERMSIG(status);
    EXPECT_EQ(WEXITSTATUS(status), 128 + sig);
    EXPECT_EQ(Slurp(dir + "/imu.csv"), old);
    EXPECT_FALSE(HasTemporary(dir));
    fs::remove_all(dir);
  }
}

// A temporary left by SIGKILL is recognised by its name (its writer is gone)
// and removed by the next run on the same output.
TEST(NoDataLoss, TheNextRunRemovesTheTemporaryOfARunKilledBySigkill) {
  const std::string dir = strapcal::test::TempDir("sigkill");
  const int status = InterruptLongSimulate(dir, false, SIGKILL);
  ASSERT_TRUE(WIFSIGNALED(status));
  ASSERT_TRUE(HasTemporary(dir)) << "SIGKILL cannot be handled: its temporary stays until the next run";
  const auto r = strapcal::test::RunCli("simulate --procedure best6 --dwell 5 --rate 20 -q --out " + dir);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_FALSE(HasTemporary(dir));
  EXPECT_TRUE(fs::exists(dir + "/imu.csv"));
  fs::remove_all(dir);
}

namespace {
// Runs `strapcal ARGS...` in a child process; returns its pid.
pid_t Spawn(const std::vector<std::string>& args) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int devnull = ::open("/dev/null", O_WRONLY);
    ::dup2(devnull, 1);
    ::dup2(devnull, 2);
    std::vector<char*> argv{const_cast<char*>(STRAPCAL_CLI)};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(STRAPCAL_CLI, argv.data());
    ::_exit(127);
  }
  return pid;
}
int Wait(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}
}  // namespace

// Two runs writing the same session directory without --force: exactly one
// succeeds, and the directory holds that run's three files, never a mix.
TEST(NoDataLoss, OfTwoSimulatesWritingOneDirectoryExactlyOneSucceedsAndItsFilesAreNotMixed) {
  const std::string dir = strapcal::test::TempDir("concurrent_simulate");
  for (int round = 0; round < 3; ++round) {
    fs::remove_all(dir + "/s");
    const pid_t a = Spawn({"simulate", "--procedure", "best6", "--dwell", "20", "--rate", "200", "--seed", "1", "-q",
                           "--out", dir + "/s"});
    const pid_t b = Spawn({"simulate", "--procedure", "best6", "--dwell", "20", "--rate", "200", "--seed", "2", "-q",
                           "--out", dir + "/s"});
    const int ra = Wait(a), rb = Wait(b);
    ASSERT_TRUE((ra == 0 && rb == 2) || (ra == 2 && rb == 0)) << "exit codes " << ra << " and " << rb;
    const std::string seed = ra == 0 ? "1" : "2";
    const std::string ref = dir + "/ref" + seed;
    if (!fs::exists(ref))
      ASSERT_EQ(strapcal::test::RunCli("simulate --procedure best6 --dwell 20 --rate 200 -q --seed " + seed + " --out " + ref)
                    .exit_code,
                0);
    for (const char* f : {"/imu.csv", "/truth.json", "/session.json"}) EXPECT_EQ(Slurp(dir + "/s" + f), Slurp(ref + f)) << f;
    EXPECT_FALSE(HasTemporary(dir + "/s"));
  }
  fs::remove_all(dir);
}

TEST(NoDataLoss, OfTwoCalibratesWritingOneResultExactlyOneSucceeds) {
  const std::string dir = strapcal::test::TempDir("concurrent_calibrate");
  ASSERT_EQ(strapcal::test::RunCli("simulate --procedure best6 --dwell 20 --rate 50 -q --out " + dir + "/s").exit_code, 0);
  for (int round = 0; round < 3; ++round) {
    fs::remove(dir + "/r.json");
    const pid_t a = Spawn({"calibrate", dir + "/s", "--method", "norm-lm", "-q", "--out", dir + "/r.json"});
    const pid_t b = Spawn({"calibrate", dir + "/s", "--method", "norm-iterative", "-q", "--out", dir + "/r.json"});
    const int ra = Wait(a), rb = Wait(b);
    ASSERT_TRUE((ra == 0 && rb == 2) || (ra == 2 && rb == 0)) << "exit codes " << ra << " and " << rb;
    EXPECT_NE(Slurp(dir + "/r.json").find(ra == 0 ? "\"norm-lm\"" : "\"norm-iterative\""), std::string::npos);
    EXPECT_FALSE(HasTemporary(dir));
  }
  fs::remove_all(dir);
}

// An output that is one of the command's inputs, by name, by a symbolic link
// or by a hard link, is refused even with --force, and the input is kept.
TEST(NoDataLoss, AnOutputThatIsAnInputIsRefusedEvenWithForceAndTheInputIsKept) {
  const std::string dir = strapcal::test::TempDir("output_is_input");
  ASSERT_EQ(strapcal::test::RunCli("simulate --procedure best6 --dwell 5 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  ASSERT_EQ(strapcal::test::RunCli("calibrate " + dir + "/s -m norm-lm -q --out " + dir + "/r.json").exit_code, 0);
  const std::string session = Slurp(dir + "/s/session.json"), imu = Slurp(dir + "/s/imu.csv"), cal = Slurp(dir + "/r.json");
  fs::create_symlink(dir + "/s/imu.csv", dir + "/link.csv");
  fs::create_hard_link(dir + "/r.json", dir + "/hard.json");
  const std::vector<std::string> runs = {
      "calibrate " + dir + "/s -m norm-lm --force -q --out " + dir + "/s/session.json",
      "calibrate " + dir + "/s/session.json -m norm-lm --force -q --out " + dir + "/s/imu.csv",
      "apply -c " + dir + "/r.json " + dir + "/s/imu.csv --force -q --out " + dir + "/link.csv",
      "apply -c " + dir + "/r.json " + dir + "/s/imu.csv --force -q --out " + dir + "/hard.json",
      "compare " + dir + "/r.json --force -q --json " + dir + "/../" + fs::path(dir).filename().string() + "/r.json",
      "report " + dir + "/r.json --session " + dir + "/s --force -q --out " + dir + "/s/session.json",
  };
  for (const auto& run : runs) {
    const auto r = strapcal::test::RunCli(run);
    EXPECT_EQ(r.exit_code, 2) << run << "\n" << r.err;
    EXPECT_NE(r.err.find("refused even with --force"), std::string::npos) << r.err;
  }
  EXPECT_EQ(Slurp(dir + "/s/session.json"), session);
  EXPECT_EQ(Slurp(dir + "/s/imu.csv"), imu);
  EXPECT_EQ(Slurp(dir + "/r.json"), cal);
  EXPECT_FALSE(HasTemporary(dir));
  EXPECT_FALSE(HasTemporary(dir + "/s"));
  fs::remove_all(dir);
}

// A dangling symbolic link is an existing output: refused without --force,
// and its target is not created.
TEST(NoDataLoss, ADanglingSymbolicLinkIsAnExistingOutput) {
  const std::string dir = strapcal::test::TempDir("dangling");
  ASSERT_EQ(strapcal::test::RunCli("simulate --procedure best6 --dwell 5 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  fs::create_symlink(dir + "/nowhere.json", dir + "/r.json");
  const auto r = strapcal::test::RunCli("calibrate " + dir + "/s -m norm-lm -q --out " + dir + "/r.json");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_EQ(r.err, "strapcal calibrate: " + dir + "/r.json: exists already (a symbolic link to a file that does not exist); "
                   "use --force to overwrite it\n");
  EXPECT_TRUE(fs::is_symlink(dir + "/r.json"));
  EXPECT_FALSE(fs::exists(dir + "/nowhere.json"));
  fs::remove_all(dir);
}

// Several outputs: all or none. An existing second output fails the command
// before anything is written, and the first output does not appear.
TEST(NoDataLoss, ACommandWithTwoOutputsWritesBothOrNone) {
  const std::string dir = strapcal::test::TempDir("all_or_none");
  ASSERT_EQ(strapcal::test::RunCli("simulate --procedure best6 --dwell 5 --rate 20 -q --out " + dir + "/s").exit_code, 0);
  std::ofstream(dir + "/t.json") << "keep\n";
  const auto r = strapcal::test::RunCli("detect " + dir + "/s/imu.csv -q --out " + dir + "/i.json --write-session " + dir + "/t.json");
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_FALSE(fs::exists(dir + "/i.json"));
  EXPECT_EQ(Slurp(dir + "/t.json"), "keep\n");
  // The demo writes a directory of results all at once: interrupted, it leaves nothing.
  const pid_t pid = Spawn({"demo", "--out", dir + "/dm"});
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(pid, SIGINT);
  const int rc = Wait(pid);
  if (rc == 130) {
    EXPECT_FALSE(fs::exists(dir + "/dm"));
    EXPECT_FALSE(HasTemporary(dir));
  } else {
    EXPECT_EQ(rc, 0) << "the demo finished before the signal";
  }
  fs::remove_all(dir);
}
