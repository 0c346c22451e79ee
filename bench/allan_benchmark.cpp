// Overlapping ADEV (octave τ) on long records: one channel and six channels.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "strapcal/allan.hpp"

namespace {
std::vector<double> Noise(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> d;
  std::vector<double> y(n);
  for (double& v : y) v = d(g);
  return y;
}

void BM_AllanOctave(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  const int channels = static_cast<int>(state.range(1));
  const std::vector<double> base = Noise(n, 12345);
  strapcal::AllanOptions o;
  o.sample_rate_hz = 100.0;
  for (auto _ : state) {
    state.PauseTiming();
    std::vector<strapcal::AllanInput> in(channels);
    for (int c = 0; c < channels; ++c) {
      in[c].name = "c" + std::to_string(c);
      in[c].samples = base;
    }
    state.ResumeTiming();
    auto r = strapcal::Allan(std::move(in), o);
    benchmark::DoNotOptimize(r);
  }
  state.SetItemsProcessed(state.iterations() * static_cast<int64_t>(n) * channels);
}
BENCHMARK(BM_AllanOctave)->Args({10'000'000, 1})->Args({10'000'000, 6})->Unit(benchmark::kMillisecond)->UseRealTime();
}  // namespace
