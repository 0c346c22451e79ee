// ParallelFor and ThreadCount (src/parallel.hpp): every job once, on any
// number of threads, and the error a user sees does not depend on that number.
#include <gtest/gtest.h>

#include <atomic>
#include <stdexcept>
#include <string>
#include <vector>

#include "../src/parallel.hpp"

namespace strapcal {
namespace {

TEST(ParallelFor, RunsEveryJobExactlyOnceOnAnyNumberOfThreads) {
  for (unsigned threads : {0u, 1u, 2u, 3u, 8u, 100u}) {
    for (std::size_t n : {std::size_t{0}, std::size_t{1}, std::size_t{7}, std::size_t{1000}}) {
      std::vector<std::atomic<int>> runs(n);
      ParallelFor(n, threads, [&](std::size_t i) { runs[i].fetch_add(1); });
      for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(runs[i].load(), 1) << "threads " << threads << ", job " << i;
    }
  }
}

TEST(ParallelFor, RethrowsTheErrorOfTheLowestFailingJobAfterRunningTheOthers) {
  for (unsigned threads : {1u, 2u, 4u}) {
    std::atomic<int> ran{0};
    try {
      ParallelFor(50, threads, [&](std::size_t i) {
        ran.fetch_add(1);
        if (i == 17 || i == 31 || i == 45) throw std::runtime_error("job " + std::to_string(i));
      });
      ADD_FAILURE() << "no exception with " << threads << " threads";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "job 17") << threads << " threads";
    }
    EXPECT_EQ(ran.load(), 50) << threads << " threads";
  }
}

TEST(ThreadCount, TakesTheRequestOrOnePerCoreButNeverMoreThanTheJobsNorFewerThanOne) {
  EXPECT_EQ(ThreadCount(3, 10), 3u);
  EXPECT_EQ(ThreadCount(3, 2), 2u);
  EXPECT_EQ(ThreadCount(5, 0), 1u);
  EXPECT_GE(ThreadCount(0, 1000), 1u);
  EXPECT_LE(ThreadCount(0, 1000, 2), 2u);
  EXPECT_EQ(ThreadCount(-4, 1), 1u);
}

}  // namespace
}  // namespace strapcal
