// Throughput of the recording reader (MB/s in the bytes_per_second column),
// on generated files in the formats of docs/reader.md: a 7-column CSV and
// the imu_tk pair (%.7e with leading spaces, like the Xsens files).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <filesystem>
#include <string>

#include "strapcal/imu_csv.hpp"
#include "strapcal/reader.hpp"

namespace {

std::string TempPath(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("strapcal_bench_" + name)).string();
}

// Writes `n` samples; returns the total size (bytes).
std::size_t MakeCsv(const std::string& path, long n) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  std::fprintf(f, "t,gx,gy,gz,ax,ay,az\n");
  for (long i = 0; i < n; ++i)
    std::fprintf(f, "%.5f,%d,%d,%d,%d,%d,%d\n", 0.01 * i, 32768 + static_cast<int>(i % 97), 32460 - static_cast<int>(i % 89),
                 32512, 33124 + static_cast<int>(i % 13), 33275, 36500 - static_cast<int>(i % 7));
  std::fclose(f);
  return std::filesystem::file_size(path);
}

std::size_t MakeImuTk(const std::string& acc, const std::string& gyro, long n) {
  for (const std::string& p : {acc, gyro}) {
    std::FILE* f = std::fopen(p.c_str(), "w");
    for (long i = 0; i < n; ++i)
      std::fprintf(f, "   %.7e   %.7e   %.7e   %.7e\n", 0.02984 + 0.01 * i, 33124.0 + i % 13, 33275.0 - i % 11,
                   36500.0 + i % 7);
    std::fclose(f);
  }
  return std::filesystem::file_size(acc) + std::filesystem::file_size(gyro);
}

void BM_ReadCsv(benchmark::State& state) {
  const std::string path = TempPath("read.csv");
  const std::size_t bytes = MakeCsv(path, state.range(0));
  for (auto _ : state) {
    strapcal::Recording r = strapcal::ReadRecording({path}, {});
    benchmark::DoNotOptimize(r.t.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(path);
}
BENCHMARK(BM_ReadCsv)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);

// strapcal's own imu.csv (sessions), through ReadImuCsv.
void BM_ReadImuCsv(benchmark::State& state) {
  const std::string path = TempPath("imu.csv");
  const std::size_t bytes = MakeCsv(path, state.range(0));
  for (auto _ : state) {
    strapcal::Recording r = strapcal::ReadImuCsv(path);
    benchmark::DoNotOptimize(r.t.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(path);
}
BENCHMARK(BM_ReadImuCsv)->Arg(100000)->Arg(1000000)->Unit(benchmark::kMillisecond);

void BM_ReadImuTkPair(benchmark::State& state) {
  const std::string a = TempPath("acc.mat"), g = TempPath("gyro.mat");
  const std::size_t bytes = MakeImuTk(a, g, state.range(0));
  for (auto _ : state) {
    strapcal::Recording r = strapcal::ReadRecording({a, g}, {});
    benchmark::DoNotOptimize(r.t.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(a);
  std::filesystem::remove(g);
}
BENCHMARK(BM_ReadImuTkPair)->Arg(51175)->Arg(1000000)->Unit(benchmark::kMillisecond);

// Streaming: samples pulled one at a time, nothing kept (memory stays at the chunk size).
void BM_StreamImuTkPair(benchmark::State& state) {
  const std::string a = TempPath("sacc.mat"), g = TempPath("sgyro.mat");
  const std::size_t bytes = MakeImuTk(a, g, state.range(0));
  for (auto _ : state) {
    strapcal::RecordingReader r({a, g}, {});
    strapcal::Sample s;
    double sum = 0;
    while (r.Next(&s)) sum += s.accel(0);
    benchmark::DoNotOptimize(sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(a);
  std::filesystem::remove(g);
}
BENCHMARK(BM_StreamImuTkPair)->Arg(1000000)->Unit(benchmark::kMillisecond);

}  // namespace

namespace {

// Streaming CSV: parse only, nothing kept. Second argument: parse threads
// (1 = the per-core figure; 0 = one per core). Times are the whole process's
// CPU (all threads) and wall time.
void BM_StreamCsv(benchmark::State& state) {
  const std::string path = TempPath("stream.csv");
  const std::size_t bytes = MakeCsv(path, state.range(0));
  strapcal::ReaderOptions o;
  o.threads = static_cast<unsigned>(state.range(1));
  for (auto _ : state) {
    strapcal::RecordingReader r({path}, o);
    strapcal::Sample s;
    double sum = 0;
    while (r.Next(&s)) sum += s.accel(0);
    benchmark::DoNotOptimize(sum);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(path);
}
BENCHMARK(BM_StreamCsv)->Args({1000000, 1})->Args({1000000, 0})->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);

// ReadRecording (into memory), one thread and one per core.
void BM_ReadCsvThreads(benchmark::State& state) {
  const std::string path = TempPath("readt.csv");
  const std::size_t bytes = MakeCsv(path, state.range(0));
  strapcal::ReaderOptions o;
  o.threads = static_cast<unsigned>(state.range(1));
  for (auto _ : state) {
    strapcal::Recording r = strapcal::ReadRecording({path}, o);
    benchmark::DoNotOptimize(r.t.data());
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(path);
}
BENCHMARK(BM_ReadCsvThreads)->Args({1000000, 1})->Args({1000000, 0})->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);

// The peer, in the same run: numpy.loadtxt on the same file (its own process;
// the time is what Python measures around the call, CPU time of the process).
void BM_NumpyLoadtxt(benchmark::State& state) {
  const std::string path = TempPath("numpy.csv");
  const std::size_t bytes = MakeCsv(path, state.range(0));
  const std::string cmd = "/usr/bin/python3 -c \"import numpy, time; t = time.process_time(); numpy.loadtxt('" + path +
                          "', delimiter=',', skiprows=1); print(time.process_time() - t)\" 2>/dev/null";
  for (auto _ : state) {
    std::FILE* p = popen(cmd.c_str(), "r");
    double seconds = -1;
    if (p == nullptr || std::fscanf(p, "%lf", &seconds) != 1) seconds = -1;
    if (p != nullptr) pclose(p);
    if (seconds <= 0) {
      state.SkipWithError("numpy is not available in /usr/bin/python3");
      break;
    }
    state.SetIterationTime(seconds);
  }
  state.SetBytesProcessed(static_cast<int64_t>(state.iterations() * bytes));
  std::filesystem::remove(path);
}
BENCHMARK(BM_NumpyLoadtxt)->Arg(1000000)->UseManualTime()->Iterations(1)->Unit(benchmark::kMillisecond);

}  // namespace
