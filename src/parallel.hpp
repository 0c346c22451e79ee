// The one way strapcal shares independent jobs among threads (Allan tiles,
// reader pieces, rotation-integration transitions, batch units). Internal.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstddef>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

namespace strapcal {

/// Threads for `jobs` independent jobs: `requested` when > 0, else one per
/// core (at most `cap`); never more than the jobs, never fewer than 1.
inline unsigned ThreadCount(int requested, std::size_t jobs, unsigned cap = 64) {
  const unsigned hw = std::clamp(std::thread::hardware_concurrency(), 1u, std::max(1u, cap));
  const unsigned n = requested > 0 ? static_cast<unsigned>(requested) : hw;
  return static_cast<unsigned>(std::max<std::size_t>(1, std::min<std::size_t>(n, jobs)));
}

/// Runs job(i) once for every i in [0, n) on up to `threads` threads, the
/// caller being one of them (threads <= 1: in order, on the caller). Jobs are
/// taken in index order as threads free up, so a job's result must not depend
/// on which thread ran it. Every job runs even when one throws; then the
/// exception of the lowest index is rethrown, so the error a user sees does
/// not depend on the thread count.
template <class Job>
void ParallelFor(std::size_t n, unsigned threads, Job&& job) {
  const std::size_t k = std::min<std::size_t>(threads, n);
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::size_t err_index = n;
  std::exception_ptr err;
  auto worker = [&] {
    for (std::size_t i; (i = next.fetch_add(1, std::memory_order_relaxed)) < n;) {
      try {
        job(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (i < err_index) {
          err_index = i;
          err = std::current_exception();
        }
      }
    }
  };
  std::vector<std::thread> pool;
  if (k > 1) pool.reserve(k - 1);
  for (std::size_t t = 1; t < k; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (err) std::rethrow_exception(err);
}

}  // namespace strapcal
