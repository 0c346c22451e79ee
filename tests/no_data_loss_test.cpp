// No data loss: outputs appear whole or not at all. SIGINT during a long
// `strapcal simulate` leaves neither a partial imu.csv nor a temporary file,
// and an existing imu.csv being overwritten with --force is kept intact.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>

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
int InterruptLongSimulate(const std::string& dir, bool force) {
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
  ::kill(pid, SIGINT);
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
