// Overlapping ADEV (octave τ) on long records, record already in memory: the
// library (one cache-blocked pass), and in the same run its baselines from
// bench/allan_reference.hpp: the one-pass-per-τ algorithm it replaced (same
// threads) and the straightforward O(N) loop per τ (one thread, what
// allantools' oadev computes; allantools itself is not in Debian).
//
//   build/bench/allan_benchmark --benchmark_repetitions=10 --benchmark_report_aggregates_only=true
//
// Args: samples, channels. Every case uses 2 worker threads except the naive loop.
// cpu_ms: CPU time of all threads per iteration (the load of other processes on a
// shared machine stretches the wall time, much less this).
#include <benchmark/benchmark.h>

#include <sys/resource.h>

#include <algorithm>
#include <random>
#include <vector>

#include "allan_reference.hpp"
#include "strapcal/allan.hpp"

namespace {
constexpr int kThreads = 2;

std::vector<double> Noise(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> d;
  std::vector<double> y(n);
  for (double& v : y) v = d(g);
  return y;
}

// CPU time of the whole process, every thread (s): with the machine shared, a
// figure the other processes' load does not stretch as it does the wall time.
double ProcessCpuSeconds() {
  rusage r{};
  getrusage(RUSAGE_SELF, &r);
  return static_cast<double>(r.ru_utime.tv_sec + r.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(r.ru_utime.tv_usec + r.ru_stime.tv_usec);
}

// Reports the CPU time of all threads per iteration as counter "cpu_ms".
class CpuClock {
 public:
  void Start() { t0_ = ProcessCpuSeconds(); }
  void Stop() { total_ += ProcessCpuSeconds() - t0_; }
  void Report(benchmark::State& state) const {
    state.counters["cpu_ms"] = 1e3 * total_ / static_cast<double>(state.iterations());
  }

 private:
  double t0_ = 0, total_ = 0;
};

strapcal::AllanOptions Options() {
  strapcal::AllanOptions o;
  o.sample_rate_hz = 100.0;
  o.num_threads = kThreads;
  return o;
}

// strapcal::Allan(): prefix sums, all τ, confidence intervals and the IEEE 952 fit.
void BM_AllanOctave(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const int channels = static_cast<int>(state.range(1));
  const std::vector<double> base = Noise(n, 12345);
  CpuClock cpu;
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<strapcal::AllanInput> in(channels);
    for (int c = 0; c < channels; ++c) {
      in[c].name = "c" + std::to_string(c);
      in[c].samples = base;
    }
    state.ResumeTiming();
    cpu.Start();
    auto r = strapcal::Allan(std::move(in), Options());
    cpu.Stop();
    benchmark::DoNotOptimize(r);
  }
  cpu.Report(state);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n) * channels);
}

// Baseline: one pass over the record per τ (strapcal before the blocked pass), same threads.
void BM_OnePassPerTau(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const int channels = static_cast<int>(state.range(1));
  const std::vector<double> base = Noise(n, 12345);
  const std::vector<std::size_t> ms = strapcal::AllanAveragingFactors(n, Options());
  CpuClock cpu;
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<std::vector<double>> in(channels, base);
    state.ResumeTiming();
    cpu.Start();
    auto r = strapcal_reference::OldAllanAdev(std::move(in), ms, kThreads);
    cpu.Stop();
    benchmark::DoNotOptimize(r);
  }
  cpu.Report(state);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n) * channels);
}

// Baseline: the straightforward loop, one thread.
void BM_NaiveLoop(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const int channels = static_cast<int>(state.range(1));
  const std::vector<double> base = Noise(n, 12345);
  const std::vector<std::size_t> ms = strapcal::AllanAveragingFactors(n, Options());
  CpuClock cpu;
  for (auto _ : state) {
    cpu.Start();
    for (int c = 0; c < channels; ++c) {
      auto r = strapcal_reference::NaiveAllanAdev(base, ms);
      benchmark::DoNotOptimize(r);
    }
    cpu.Stop();
  }
  cpu.Report(state);
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n) * channels);
}

// Best and worst of the repetitions too: the machine is shared, the best is the figure.
double Min(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }
double Max(const std::vector<double>& v) { return *std::max_element(v.begin(), v.end()); }
#define STRAPCAL_ALLAN_BENCH(fn) \
  BENCHMARK(fn)->Unit(benchmark::kMillisecond)->UseRealTime()->ComputeStatistics("min", Min)->ComputeStatistics("max", Max)

STRAPCAL_ALLAN_BENCH(BM_AllanOctave)->Args({10'000'000, 1})->Args({10'000'000, 6});
STRAPCAL_ALLAN_BENCH(BM_OnePassPerTau)->Args({10'000'000, 1})->Args({10'000'000, 6});
STRAPCAL_ALLAN_BENCH(BM_NaiveLoop)->Args({10'000'000, 1});
}  // namespace
