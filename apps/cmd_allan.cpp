// strapcal allan: overlapping Allan deviation and IEEE 952 noise terms of a
// recording read by the one reader (reader.hpp, its flags as every command's). See docs/allan.md.
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <vector>

#include "commands.hpp"
#include "unused_options.hpp"
#include "recording_options.hpp"
#include "strapcal/parameter_check.hpp"
#include "strapcal/allan.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/still_spans.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {
namespace {

struct AllanArgs {
  std::vector<std::string> inputs;
  std::string out, kalibr, channels, taus = "octave";
  double jitter_tolerance = 0.01;
  bool quiet = false, resample = false, force = false;
  int threads = 0;
  int rest = 0;  // 1-based: only the K-th detected rest; 0: the whole record
  ReaderArgs reader;
};

// A text progress bar on stderr, drawn only when stderr is a terminal.
class Progress {
 public:
  Progress(bool enabled) : enabled_(enabled && ::isatty(STDERR_FILENO)) {}
  void Show(const char* what, double fraction) {
    if (!enabled_) return;
    std::lock_guard<std::mutex> lock(mu_);
    const int pct = static_cast<int>(fraction * 100);
    if (pct == last_ && what == what_) return;
    last_ = pct;
    what_ = what;
    const int width = 40, fill = pct * width / 100;
    std::fprintf(stderr, "\r%-8s [%s%s] %3d%%", what, std::string(fill, '#').c_str(),
                 std::string(width - fill, ' ').c_str(), pct);
    std::fflush(stderr);
  }
  void Done() {
    if (enabled_ && last_ >= 0) {
      Show(what_, 1.0);
      std::fprintf(stderr, "\n");
    }
    last_ = -1;
  }

 private:
  bool enabled_;
  std::mutex mu_;
  int last_ = -1;
  const char* what_ = nullptr;
};

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t p = s.find(sep, start);
    std::string f = s.substr(start, p == std::string::npos ? std::string::npos : p - start);
    while (!f.empty() && f.back() == ' ') f.pop_back();
    while (!f.empty() && f.front() == ' ') f.erase(f.begin());
    out.push_back(f);
    if (p == std::string::npos) break;
    start = p + 1;
  }
  return out;
}

struct Loaded {
  std::vector<AllanInput> channels;
  double sample_rate_hz = 0;
  // The accelerometer channels ax, ay, az for the motion check: indices into
  // `channels`, or -1 for one kept in `extra` only (not asked for).
  bool has_accel = false;
  int accel_index[3] = {-1, -1, -1};
  std::vector<double> extra[3];
  std::span<const double> Accel(int k) const {
    return accel_index[k] >= 0 ? std::span<const double>(channels[accel_index[k]].samples) : std::span<const double>(extra[k]);
  }
};

// The reader's defaults for allan: rates in rad/s, specific force in m/s^2,
// and only the channels asked for (or those the file has) are required.
ReaderOptions AllanReaderBase() {
  ReaderOptions o;
  o.gyro_unit = ValueUnit::kRadPerS;
  o.accel_unit = ValueUnit::kMPerS2;
  for (std::size_t c = 1; c < 7; ++c) o.required[c] = false;
  return o;
}

// Warnings for what allan cannot know (issue 18, class 9): a triad with a
// channel missing (a garbled or dropped column is otherwise analysed away
// silently), and values taken as SI that are all whole numbers, as counts are.
void WarnMissingChannelsAndCounts(const AllanArgs& a, const RecordingReader& reader,
                                  const std::vector<std::size_t>& wanted, const Loaded& out) {
  if (a.channels.empty())
    for (std::size_t first : {1, 4}) {
      std::vector<std::string> missing;
      for (std::size_t c = first; c < first + 3; ++c)
        if (!reader.has_channel(c)) missing.push_back(kChannelNames[c]);
      if (!missing.empty() && missing.size() < 3)
        fmt::print(stderr,
                   "warning: {}: no {} column ({}); analysing the channels found; map it with --columns {}=NAME, or "
                   "name the channels to analyse with --channels\n",
                   reader.source(), fmt::join(missing, ", "), reader.describe_columns(), missing.front());
    }
  for (const bool gyro : {true, false}) {
    if (gyro ? (a.reader.gyro_unit || a.reader.gyro_scale) : (a.reader.accel_unit || a.reader.accel_scale)) continue;
    bool any = false, whole = true;
    for (std::size_t i = 0; i < wanted.size() && whole; ++i) {
      if ((wanted[i] <= 3) != gyro) continue;
      any = true;
      for (double x : out.channels[i].samples)
        if (x != std::floor(x)) { whole = false; break; }
    }
    if (any && whole)
      fmt::print(stderr,
                 "warning: {}: every {} value is a whole number, as counts are, and no unit was given: they are taken "
                 "as {}; give the recording's unit with {} ({})\n",
                 reader.source(), gyro ? "gyro" : "accelerometer", gyro ? "rad/s" : "m/s^2",
                 gyro ? "--gyro-unit" : "--accel-unit", gyro ? "counts, deg/s, deg/h, rad/s" : "counts, g, mg, m/s^2");
  }
}

// Reads the recording with the one reader, streaming: only the selected
// channels are stored (in SI, or counts); timestamps are checked on the fly
// and kept only for --resample.
Loaded ReadChannels(const AllanArgs& a, Progress& progress) {
  ReaderOptions ro = a.reader.Resolve(AllanReaderBase());
  std::vector<std::size_t> wanted;
  if (!a.channels.empty())
    for (const std::string& w : Split(a.channels, ',')) {
      const auto it = std::find(kChannelNames.begin() + 1, kChannelNames.end(), w);
      if (it == kChannelNames.end())
        throw UsageError(fmt::format("unknown channel \"{}\"; expected gx, gy, gz, ax, ay or az", Printable(w, 40)));
      if (std::find(wanted.begin(), wanted.end(), static_cast<std::size_t>(it - kChannelNames.begin())) != wanted.end())
        throw UsageError(fmt::format("--channels names {} twice; name each channel once", w));
      wanted.push_back(static_cast<std::size_t>(it - kChannelNames.begin()));
      ro.required[wanted.back()] = true;
    }
  RecordingReader reader(a.inputs, ro);
  if (wanted.empty())
    for (std::size_t c = 1; c < 7; ++c)
      if (reader.has_channel(c)) wanted.push_back(c);
  if (wanted.empty())
    throw Error(fmt::format("{}: no gyro or accelerometer column found ({}); map them with --columns gx=NAME,...",
                            reader.source(), reader.describe_columns()));
  std::uint64_t file_size = 0;
  for (const auto& f : a.inputs) {
    std::error_code ec;
    const auto n = std::filesystem::file_size(f, ec);
    if (!ec) file_size += n;
  }
  Loaded out;
  out.has_accel = reader.has_channel(4) && reader.has_channel(5) && reader.has_channel(6);
  for (std::size_t i = 0; i < wanted.size(); ++i)
    if (wanted[i] >= 4) out.accel_index[wanted[i] - 4] = static_cast<int>(i);
  out.channels.resize(wanted.size());
  for (std::size_t i = 0; i < wanted.size(); ++i) {
    AllanInput& c = out.channels[i];
    c.name = kChannelNames[wanted[i]];
    const bool gyro = wanted[i] <= 3;
    const ValueUnit u = gyro ? ro.gyro_unit : ro.accel_unit;
    c.unit = u == ValueUnit::kCounts ? "counts" : gyro ? "rad/s" : "m/s^2";
  }
  // Reserve from the length of the first data line (×1/0.7 for shorter lines later);
  // capacity that is never touched costs no resident memory.
  const std::size_t guess = static_cast<std::size_t>(
      std::max<std::uint64_t>(16, file_size / std::max<std::uint64_t>(8, reader.first_line_length() * 7 / 10)));
  for (auto& c : out.channels) c.samples.reserve(guess);
  for (int k = 0; k < 3; ++k)
    if (out.has_accel && out.accel_index[k] < 0) out.extra[k].reserve(guess);
  std::vector<double> t_store;
  if (a.resample) t_store.reserve(guess);

  double t_first = 0, t_prev = 0, min_dt = INFINITY, max_dt = -INFINITY;
  std::size_t n = 0;
  // Straight into the channels asked for; the times in blocks (kept in the cache) for the checks.
  std::vector<double> bt;
  constexpr std::size_t kBlock = 1 << 14;
  bt.reserve(kBlock);
  std::array<std::vector<double>*, 7> columns{};
  columns[0] = &bt;
  for (std::size_t i = 0; i < wanted.size(); ++i) columns[wanted[i]] = &out.channels[i].samples;
  for (int k = 0; k < 3; ++k)
    if (out.has_accel && out.accel_index[k] < 0) columns[4 + k] = &out.extra[k];
  while (true) {
    bt.clear();
    const std::size_t got = reader.Read(columns, kBlock);
    if (got == 0) break;
    if (n == 0) t_first = t_prev = bt[0];
    double lo = min_dt, hi = max_dt, prev = t_prev;  // in registers, not through the stack
    for (std::size_t j = n == 0 ? 1 : 0; j < got; ++j) {
      const double dt = bt[j] - prev;
      lo = std::min(lo, dt);
      hi = std::max(hi, dt);
      prev = bt[j];
    }
    min_dt = lo, max_dt = hi, t_prev = prev;
    if (a.resample) t_store.insert(t_store.end(), bt.begin(), bt.end());
    if (file_size > 0 && (n >> 16) != ((n + got) >> 16))
      progress.Show("reading", static_cast<double>(reader.bytes_read()) / static_cast<double>(file_size));
    n += got;
  }
  progress.Done();
  if (reader.report().skipped) fmt::print(stderr, "warning: {}\n", reader.report().Summary());
  if (n < 3) throw Error(fmt::format("{}: record too short: {} samples; need at least 3", reader.source(), n));

  // A unit it cannot know: values no sensor gives in the unit assumed are counts or another unit.
  for (std::size_t i = 0; i < wanted.size(); ++i) {
    const bool gyro = wanted[i] <= 3;
    if ((gyro ? ro.gyro_unit : ro.accel_unit) == ValueUnit::kCounts) continue;
    const double range = SensorRange(gyro ? Sensor::kGyro : Sensor::kAccel);
    // The mean summed in order is at most max|x| (1 + 2^-53)^(n+1) in magnitude: a channel whose
    // largest value is well inside the range passes without that sum (one chain of additions).
    const std::vector<double>& y = out.channels[i].samples;
    double big[4] = {0, 0, 0, 0};
    std::size_t k = 0;
    for (; k + 4 <= y.size(); k += 4)
      for (int l = 0; l < 4; ++l) big[l] = std::max(big[l], std::abs(y[k + l]));
    for (; k < y.size(); ++k) big[0] = std::max(big[0], std::abs(y[k]));
    if (std::max(std::max(big[0], big[1]), std::max(big[2], big[3])) * (1 + 1e-6) <= range && n < 1'000'000'000)
      continue;
    double mean = 0;
    for (double x : y) mean += x / static_cast<double>(n);
    if (!(std::abs(mean) <= range))
      throw Error(fmt::format("{}: column {}: its mean, {:.6g}, is beyond any {}'s range ({:g} {}); the recording is in "
                              "counts or another unit: give it with {} (counts, {})",
                              reader.source(), out.channels[i].name, mean, gyro ? "gyro" : "accelerometer", range,
                              gyro ? "rad/s" : "m/s^2", gyro ? "--gyro-unit" : "--accel-unit",
                              gyro ? "deg/s, deg/h, rad/s" : "g, mg, m/s^2"));
  }
  WarnMissingChannelsAndCounts(a, reader, wanted, out);
  const double interval = (t_prev - t_first) / static_cast<double>(n - 1);
  const double jitter = std::max(max_dt - interval, interval - min_dt);
  const bool uniform = jitter <= a.jitter_tolerance * interval;
  if (!uniform && !a.resample)
    throw Error(fmt::format(
        "{}: timestamps are not uniform: mean interval {:.6g} s, jitter {:.6g} s ({:.3g} % of the interval) exceeds "
        "the tolerance of {:.3g} %; resample the record first (--resample)",
        reader.source(), interval, jitter, 100 * jitter / interval, 100 * a.jitter_tolerance));
  out.sample_rate_hz = 1.0 / interval;
  if (a.resample) {
    for (auto& c : out.channels) c.samples = ResampleUniform(t_store, c.samples, out.sample_rate_hz);
    for (auto& e : out.extra)
      if (!e.empty()) e = ResampleUniform(t_store, e, out.sample_rate_hz);
  }
  return out;
}

nlohmann::json Finite(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
nlohmann::json Array(const std::vector<double>& v) {
  nlohmann::json a = nlohmann::json::array();
  for (double x : v) a.push_back(Finite(x));
  return a;
}

const char* kTermNames[5] = {"white_noise_density", "bias_instability", "random_walk", "quantization", "rate_ramp"};
const AllanTerm& TermByName(const AllanTerms& t, int i) {
  const AllanTerm* all[5] = {&t.white_noise_density, &t.bias_instability, &t.random_walk, &t.quantization,
                             &t.rate_ramp};
  return *all[i];
}

nlohmann::json ToJson(const AllanResult& r, const AllanArgs& a) {
  nlohmann::json j;
  j["input"] = a.inputs.size() == 2 ? a.inputs[0] + " + " + a.inputs[1] : a.inputs[0];
  j["samples"] = r.samples;
  j["sample_rate_hz"] = r.sample_rate_hz;
  j["taus"] = a.taus;
  j["channels"] = nlohmann::json::object();
  for (const AllanCurve& c : r.channels) {
    nlohmann::json o;
    o["unit"] = c.unit;
    o["tau_s"] = Array(c.tau_s);
    o["adev"] = Array(c.adev);
    o["adev_low"] = Array(c.adev_low);
    o["adev_high"] = Array(c.adev_high);
    o["edf"] = Array(c.edf);
    o["n_clusters"] = c.n_clusters;
    for (int i = 0; i < 5; ++i) {
      const AllanTerm& t = TermByName(c.terms, i);
      nlohmann::json tj = {{"value", Finite(t.value)}, {"sd", Finite(t.sd)}, {"tau_min_s", Finite(t.tau_min_s)},
                           {"tau_max_s", Finite(t.tau_max_s)}, {"unit", t.unit}};
      double ev, es;
      std::string eu;
      if (std::isfinite(t.value) && AllanTermEngineering(c.unit, kTermNames[i], t.value, &ev, &eu)) {
        AllanTermEngineering(c.unit, kTermNames[i], std::isfinite(t.sd) ? t.sd : NAN, &es, &eu);
        tj["engineering"] = {{"value", Finite(ev)}, {"sd", Finite(es)}, {"unit", eu}};
      }
      o[kTermNames[i]] = tj;
    }
    o["fit_chi2_per_dof"] = Finite(c.terms.chi2_per_dof);
    j["channels"][c.name] = o;
  }
  return j;
}

std::string Table(const AllanResult& r) {
  std::string s = fmt::format("Allan deviation: {} samples at {:.6g} Hz ({:.6g} s)\n", r.samples, r.sample_rate_hz,
                              r.samples / r.sample_rate_hz);
  s += fmt::format("{:<8} {:<20} {:>12} {:>10} {:<16} {:>10} {:>10}\n", "channel", "term", "value", "sd", "unit",
                   "tau_min_s", "tau_max_s");
  for (const AllanCurve& c : r.channels) {
    for (int i = 0; i < 5; ++i) {
      const AllanTerm& t = TermByName(c.terms, i);
      double v = t.value, sd = t.sd;
      std::string u = t.unit;
      double ev, es;
      std::string eu;
      if (std::isfinite(v) && AllanTermEngineering(c.unit, kTermNames[i], v, &ev, &eu)) {
        AllanTermEngineering(c.unit, kTermNames[i], sd, &es, &eu);
        v = ev, sd = es, u = eu;
      }
      s += fmt::format("{:<8} {:<20} {:>12.5g} {:>10.3g} {:<16} {:>10.4g} {:>10.4g}\n", c.name, kTermNames[i], v, sd,
                       u, t.tau_min_s, t.tau_max_s);
    }
  }
  return s;
}

std::string KalibrYaml(const AllanResult& r) {
  double sum[2][2] = {{0, 0}, {0, 0}};
  int count[2] = {0, 0};
  for (const AllanCurve& c : r.channels) {
    const int g = c.name == "gx" || c.name == "gy" || c.name == "gz" ? 0
                  : c.name == "ax" || c.name == "ay" || c.name == "az" ? 1 : -1;
    if (g < 0) continue;
    const double nd = c.terms.white_noise_density.value, rw = c.terms.random_walk.value;
    sum[g][0] += std::isfinite(nd) ? nd : 0;
    sum[g][1] += std::isfinite(rw) ? rw : 0;
    ++count[g];
  }
  if (count[0] == 0 || count[1] == 0)
    throw UsageError("--kalibr needs the gyro channels gx, gy, gz and the accelerometer channels ax, ay, az");
  return fmt::format(
      "# Kalibr IMU noise model written by strapcal allan (mean over the axes, continuous time).\n"
      "#Accelerometers\n"
      "accelerometer_noise_density: {:.6e}   # m/s^2/sqrt(Hz)\n"
      "accelerometer_random_walk: {:.6e}     # m/s^3/sqrt(Hz)\n"
      "#Gyroscopes\n"
      "gyroscope_noise_density: {:.6e}       # rad/s/sqrt(Hz)\n"
      "gyroscope_random_walk: {:.6e}         # rad/s^2/sqrt(Hz)\n"
      "rostopic: /imu0\n"
      "update_rate: {:g}                     # Hz\n",
      sum[1][0] / count[1], sum[1][1] / count[1], sum[0][0] / count[0], sum[0][1] / count[0], r.sample_rate_hz);
}

// The motion check (still_spans.hpp) on the accelerometer channels: a warning
// naming --rest when the record moves; with --rest K, the channels cut to the
// K-th rest, whose JSON ("rest": k, of, t0_s, t1_s from the record's start) is returned.
std::string CheckMotion(const AllanArgs& a, Loaded* in) {
  const std::string source = a.inputs.size() == 2 ? a.inputs[0] + " + " + a.inputs[1] : a.inputs[0];
  if (!in->has_accel) {
    if (a.rest > 0)
      throw UsageError(fmt::format("--rest needs the accelerometer columns ax, ay, az to find the rests; {} has none "
                                   "mapped (--columns ax=NAME,...)", Printable(source, 200)));
    return {};
  }
  const StillSpanOptions so;
  const std::vector<StillSpan> rests = StillSpans(in->Accel(0), in->Accel(1), in->Accel(2), in->sample_rate_hz, so);
  const std::size_t n = in->Accel(0).size(), h = static_cast<std::size_t>(so.window_samples / 2);
  const std::size_t edge = h + static_cast<std::size_t>(std::llround(so.trim_s * in->sample_rate_hz)) + 1;
  const bool moves = rests.size() != 1 || rests[0].i0 > edge || rests[0].i1 + edge < n;
  auto t = [&](std::size_t i) { return static_cast<double>(i) / in->sample_rate_hz; };
  if (a.rest > 0 && rests.empty())
    throw Error(fmt::format("--rest {}: {} has no rest (accelerometer variance below {:g} times its quiet level for at "
                            "least {:g} s): it moves throughout or is too short", a.rest, Printable(source, 200),
                            so.multiplier, so.min_duration_s));
  if (a.rest > static_cast<int>(rests.size()))
    throw Error(fmt::format("--rest {}: {} has {} rest{} (accelerometer variance below {:g} times its quiet level for "
                            "at least {:g} s); give K from 1 to {}", a.rest, Printable(source, 200), rests.size(),
                            rests.size() == 1 ? "" : "s", so.multiplier, so.min_duration_s, rests.size()));
  if (a.rest > 0) {
    const StillSpan sp = rests[static_cast<std::size_t>(a.rest - 1)];
    for (auto& c : in->channels)
      c.samples = std::vector<double>(c.samples.begin() + static_cast<long>(sp.i0), c.samples.begin() + static_cast<long>(sp.i1));
    return nlohmann::json({{"k", a.rest}, {"of", rests.size()}, {"t0_s", t(sp.i0)}, {"t1_s", t(sp.i1)}}).dump();
  }
  if (moves) {
    // The first sample that is not still, for the user to look at.
    std::size_t first = rests.empty() || rests[0].i0 > edge ? 0 : rests[0].i1;
    const std::string what = rests.empty() ? "no rest: it moves throughout"
                             : fmt::format("{} rest{} and motion", rests.size(), rests.size() == 1 ? "" : "s");
    const std::string advice = rests.empty() ? "record the IMU at rest"
                               : fmt::format("give --rest K (1 to {}) to use the K-th rest only", rests.size());
    fmt::print(stderr,
               "warning: {}: the recording moves, {} (accelerometer variance above {:g} times its quiet level, first at "
               "{:.1f} s); the Allan deviation of a moving record does not give its noise terms: {}\n",
               Printable(source, 200), what, so.multiplier, t(first), advice);
  }
  return {};
}

void Run(const AllanArgs& a) {
  if (a.out.empty()) throw UsageError("--out is required");
  OutputSet outs(a.force);
  DeclareInputs(outs, a.inputs, "the recording");
  outs.Output(a.out, "--out");
  outs.Output(a.kalibr, "--kalibr");
  if (!(a.jitter_tolerance > 0)) throw UsageError("--jitter-tolerance must be > 0");
  AllanOptions o;
  o.taus = ParseTauSelection(a.taus, &o.taus_per_decade);
  o.num_threads = a.threads;
  Progress progress(!a.quiet);
  Loaded in = ReadChannels(a, progress);
  o.sample_rate_hz = in.sample_rate_hz;
  const std::string rest = CheckMotion(a, &in);
  const bool long_input = in.channels.empty() ? false : in.channels[0].samples.size() >= 1'000'000;
  if (long_input) o.progress = [&](double f) { progress.Show("allan", f); };
  const AllanResult r = Allan(std::move(in.channels), o);
  progress.Done();
  std::string kalibr;
  if (!a.kalibr.empty()) kalibr = KalibrYaml(r);
  nlohmann::json j = ToJson(r, a);
  if (!rest.empty()) j["rest"] = nlohmann::json::parse(rest);
  WriteFileAtomic(a.out, j.dump(1) + "\n");
  if (!a.kalibr.empty()) WriteFileAtomic(a.kalibr, kalibr);
  outs.Commit();
  std::fputs(Table(r).c_str(), stdout);
}

}  // namespace

void AddAllan(CLI::App& app) {
  auto args = std::make_shared<AllanArgs>();
  CLI::App* s = app.add_subcommand("allan", "Overlapping Allan deviation and IEEE 952 noise terms of a recording");
  s->add_option("recording", args->inputs,
                "Recording file(s): one table (e.g. t,gx,gy,gz,ax,ay,az), or the imu_tk pair (accel file, gyro file)")
      ->required();
  s->add_option("--out", args->out, "output JSON (written atomically)")->required();
  s->add_option("--channels", args->channels, "comma-separated channels of gx, gy, gz, ax, ay, az (default: those the file has)");
  s->add_option("--taus", args->taus, "octave | decade | all | <n>-per-decade")->capture_default_str();
  AddReaderOptions(s, &args->reader, AllanReaderBase());
  s->add_option("--kalibr", args->kalibr, "also write a Kalibr-style imu.yaml");
  s->add_flag("--resample", args->resample, "resample non-uniform timestamps linearly onto a uniform grid");
  s->add_option("--jitter-tolerance", args->jitter_tolerance, "allowed timestamp jitter (fraction of the interval)")
      ->capture_default_str();
  s->add_option("--threads", args->threads, "worker threads (0: all cores; at most 1024)")
      ->check(CLI::Range(0, 1024))
      ->capture_default_str();
  s->add_option("--rest", args->rest,
                 "only the K-th rest the static detector finds (1-based); the recording needs the accelerometer "
                 "columns")
      ->check(WholeNumber(1 << 30, 1));
  s->add_flag("--quiet", args->quiet, "no progress bar");
  s->add_flag("--force", args->force, "overwrite existing output files");
  s->callback([args, s] {
    RefuseGiven(*s, args->resample, {"--jitter-tolerance"},
                "it decides whether timestamps are uniform enough to use as they are, and --resample "
                "resamples them whatever their jitter");
    const ReaderOptions ro = args->reader.Resolve(AllanReaderBase());
    if (!args->kalibr.empty() && (ro.gyro_unit == ValueUnit::kCounts || ro.accel_unit == ValueUnit::kCounts))
      throw UsageError("--kalibr: Kalibr's noise model is in rad/s and m/s^2, and the recording is read in counts; give "
                       "--gyro-unit and --accel-unit (e.g. deg/s and g)");
    Run(*args);
  });
}

}  // namespace strapcal::cli
