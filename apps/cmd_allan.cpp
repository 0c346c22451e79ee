// strapcal allan: overlapping Allan deviation and IEEE 952 noise terms of a
// recording in the simulator's CSV format (t,gx,gy,gz,ax,ay,az). See docs/allan.md.
#include <fast_float/fast_float.h>
#include <fmt/format.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "commands.hpp"
#include "strapcal/allan.hpp"
#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"
#include "strapcal/units.hpp"

namespace strapcal::cli {
namespace {

struct AllanArgs {
  std::string input, out, kalibr, channels, taus = "octave", gyro_unit = "rad/s", accel_unit = "m/s^2";
  double rate_hz = 0, jitter_tolerance = 0.01;
  bool quiet = false, resample = false, force = false;
  int threads = 0;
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

double UnitFactor(const std::string& unit, bool gyro) {
  if (gyro) {
    if (unit == "rad/s") return 1.0;
    if (unit == "deg/s") return units::kDeg;
    if (unit == "deg/h") return units::kDegPerHour;
    throw UsageError(fmt::format("invalid --gyro-unit \"{}\"; expected rad/s, deg/s or deg/h", unit));
  }
  if (unit == "m/s^2") return 1.0;
  if (unit == "g") return units::kStandardGravity;
  if (unit == "mg") return units::kMilliG;
  if (unit == "ug") return units::kMicroG;
  throw UsageError(fmt::format("invalid --accel-unit \"{}\"; expected m/s^2, g, mg or ug", unit));
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t p = s.find(sep, start);
    std::string f = s.substr(start, p == std::string::npos ? std::string::npos : p - start);
    while (!f.empty() && (f.back() == '\r' || f.back() == ' ')) f.pop_back();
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
};

// Reads the simulator's CSV: a header line naming the columns, the first one
// `t` (s), then numbers. Only the selected channels are stored (converted to
// SI); timestamps are checked on the fly and kept only for --resample.
Loaded ReadRecording(const AllanArgs& a, Progress& progress) {
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> f(std::fopen(a.input.c_str(), "rb"), &std::fclose);
  if (!f) throw Error(fmt::format("{}: cannot open: {}", a.input, std::strerror(errno)));
  std::fseek(f.get(), 0, SEEK_END);
  const long file_size = std::ftell(f.get());
  std::fseek(f.get(), 0, SEEK_SET);

  constexpr std::size_t kChunk = 8 << 20;
  std::vector<char> buf(kChunk + 1);
  std::size_t have = 0, pos = 0, consumed = 0;
  long line_no = 0;
  bool eof = false;
  // Returns the next line (without '\n') or false at the end of the file.
  auto next_line = [&](const char** b, const char** e) -> bool {
    while (true) {
      const char* nl = static_cast<const char*>(std::memchr(buf.data() + pos, '\n', have - pos));
      if (nl || (eof && pos < have)) {
        *b = buf.data() + pos;
        *e = nl ? nl : buf.data() + have;
        consumed += (*e - *b) + 1;
        pos = (*e - buf.data()) + 1;
        if (pos > have) pos = have;
        ++line_no;
        return true;
      }
      if (eof) return false;
      std::memmove(buf.data(), buf.data() + pos, have - pos);
      have -= pos;
      pos = 0;
      if (have == buf.size() - 1) buf.resize(buf.size() * 2);
      const std::size_t want = buf.size() - 1 - have;
      const std::size_t got = std::fread(buf.data() + have, 1, want, f.get());
      have += got;
      if (got < want) eof = true;
    }
  };

  const char *b, *e;
  if (!next_line(&b, &e)) throw Error(a.input, 0, 0, "empty file; expected a header line t,gx,gy,gz,ax,ay,az");
  const std::vector<std::string> header = Split(std::string(b, e), ',');
  if (header.empty() || header[0] != "t")
    throw Error(a.input, 1, 1, fmt::format("expected the first column to be \"t\" (s), got \"{}\"", Printable(header[0], 80)));
  std::vector<std::string> wanted;
  if (a.channels.empty()) wanted.assign(header.begin() + 1, header.end());
  else wanted = Split(a.channels, ',');
  std::vector<int> column_of;  // index into header for each wanted channel
  for (const auto& w : wanted) {
    const auto it = std::find(header.begin() + 1, header.end(), w);
    if (it == header.end()) {
      std::string list;
      for (std::size_t i = 1; i < header.size(); ++i) list += (i > 1 ? ", " : "") + header[i];
      throw UsageError(fmt::format("unknown channel \"{}\"; the file has {}", w, Printable(list, 200)));
    }
    column_of.push_back(static_cast<int>(it - header.begin()));
  }
  std::vector<int> slot(header.size(), -1);  // header column → channel slot
  for (std::size_t i = 0; i < column_of.size(); ++i) slot[column_of[i]] = static_cast<int>(i);

  Loaded out;
  out.channels.resize(wanted.size());
  std::vector<double> scale(wanted.size());
  for (std::size_t i = 0; i < wanted.size(); ++i) {
    AllanInput& c = out.channels[i];
    c.name = wanted[i];
    const bool gyro = !c.name.empty() && c.name[0] == 'g', accel = !c.name.empty() && c.name[0] == 'a';
    scale[i] = gyro ? UnitFactor(a.gyro_unit, true) : accel ? UnitFactor(a.accel_unit, false) : 1.0;
    c.unit = gyro ? "rad/s" : accel ? "m/s^2" : "1";
  }
  // Reserve from the length of the first data line (×1/0.7 for shorter lines later);
  // capacity that is never touched costs no resident memory.
  bool have_line = next_line(&b, &e);
  const std::size_t guess = static_cast<std::size_t>(
      std::max<long>(16, file_size / std::max<long>(8, static_cast<long>(e - b) * 7 / 10)));
  for (auto& c : out.channels) c.samples.reserve(guess);
  std::vector<double> t_store;
  if (a.resample) t_store.reserve(guess);

  const std::size_t ncol = header.size();
  double t_first = 0, t_prev = 0, min_dt = INFINITY, max_dt = -INFINITY;
  std::size_t n = 0;
  std::vector<double> row(ncol);
  for (; have_line; have_line = next_line(&b, &e)) {
    if (b == e || (e - b == 1 && *b == '\r')) continue;  // blank line
    const char* p = b;
    for (std::size_t col = 0; col < ncol; ++col) {
      while (p < e && *p == ' ') ++p;
      double v;
      const auto r = fast_float::from_chars(p, e, v);
      const char* q = r.ptr;
      while (q < e && (*q == ' ' || *q == '\r')) ++q;
      const bool last = col + 1 == ncol;
      if (r.ec != std::errc() || (last ? q != e : (q == e || *q != ','))) {
        if (r.ec == std::errc() && !last && q == e)
          throw Error(a.input, line_no, 0, fmt::format("expected {} columns, got {}", ncol, col + 1));
        const char* fe = static_cast<const char*>(std::memchr(p, ',', e - p));
        std::string field(p, fe ? fe : e);
        while (!field.empty() && field.back() == '\r') field.pop_back();
        if (r.ec == std::errc() && last)
          throw Error(a.input, line_no, 0, fmt::format("expected {} columns, got more", ncol));
        throw Error(a.input, line_no, static_cast<long>(col + 1),
                    fmt::format("column \"{}\": expected a number{}, got \"{}\"", header[col],
                                col == 0 ? " (s)" : "", Printable(field)));
      }
      if (!std::isfinite(v))
        throw Error(a.input, line_no, static_cast<long>(col + 1),
                    fmt::format("column \"{}\": sample is not finite ({})", header[col], v));
      row[col] = v;
      p = last ? q : q + 1;
    }
    const double t = row[0];
    if (n == 0) t_first = t;
    else {
      const double dt = t - t_prev;
      if (!(dt > 0))
        throw Error(a.input, line_no, 1,
                    fmt::format("timestamps are not increasing: t = {:.9g} s after {:.9g} s", t, t_prev));
      min_dt = std::min(min_dt, dt);
      max_dt = std::max(max_dt, dt);
    }
    t_prev = t;
    for (std::size_t col = 1; col < ncol; ++col)
      if (slot[col] >= 0) out.channels[slot[col]].samples.push_back(row[col] * scale[slot[col]]);
    if (a.resample) t_store.push_back(t);
    ++n;
    if ((n & 0xFFFF) == 0 && file_size > 0) progress.Show("reading", static_cast<double>(consumed) / file_size);
  }
  progress.Done();
  if (n < 3) throw Error(a.input, 0, 0, fmt::format("record too short: {} samples; need at least 3", n));

  const double interval = (t_prev - t_first) / static_cast<double>(n - 1);
  const double jitter = std::max(max_dt - interval, interval - min_dt);
  const bool uniform = jitter <= a.jitter_tolerance * interval;
  if (!uniform && !a.resample)
    throw Error(fmt::format(
        "{}: timestamps are not uniform: mean interval {:.6g} s, jitter {:.6g} s ({:.3g} % of the interval) exceeds "
        "the tolerance of {:.3g} %; resample the record first (--resample)",
        a.input, interval, jitter, 100 * jitter / interval, 100 * a.jitter_tolerance));
  out.sample_rate_hz = a.rate_hz > 0 ? a.rate_hz : 1.0 / interval;
  if (a.rate_hz > 0 && std::fabs(a.rate_hz * interval - 1) > a.jitter_tolerance && !a.resample)
    throw Error(fmt::format("{}: --rate {:.6g} Hz disagrees with the timestamps (mean rate {:.6g} Hz)", a.input,
                            a.rate_hz, 1 / interval));
  if (a.resample) {
    for (auto& c : out.channels) c.samples = ResampleUniform(t_store, c.samples, out.sample_rate_hz);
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
  j["input"] = a.input;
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

void Run(const AllanArgs& a) {
  RefuseExisting(a.out, a.force);
  RefuseExisting(a.kalibr, a.force);
  if (a.out.empty()) throw UsageError("--out is required");
  if (!(a.jitter_tolerance > 0)) throw UsageError("--jitter-tolerance must be > 0");
  AllanOptions o;
  o.taus = ParseTauSelection(a.taus, &o.taus_per_decade);
  o.num_threads = a.threads;
  Progress progress(!a.quiet);
  Loaded in = ReadRecording(a, progress);
  o.sample_rate_hz = in.sample_rate_hz;
  const bool long_input = in.channels.empty() ? false : in.channels[0].samples.size() >= 1'000'000;
  if (long_input) o.progress = [&](double f) { progress.Show("allan", f); };
  const AllanResult r = Allan(std::move(in.channels), o);
  progress.Done();
  std::string kalibr;
  if (!a.kalibr.empty()) kalibr = KalibrYaml(r);
  WriteFileAtomic(a.out, ToJson(r, a).dump(1) + "\n");
  if (!a.kalibr.empty()) WriteFileAtomic(a.kalibr, kalibr);
  std::fputs(Table(r).c_str(), stdout);
}

}  // namespace

void AddAllan(CLI::App& app) {
  auto args = std::make_shared<AllanArgs>();
  CLI::App* s = app.add_subcommand("allan", "Overlapping Allan deviation and IEEE 952 noise terms of a recording");
  s->add_option("recording", args->input, "CSV with header t,gx,gy,gz,ax,ay,az (t in s)")->required();
  s->add_option("--out", args->out, "output JSON (written atomically)")->required();
  s->add_option("--channels", args->channels, "comma-separated channel names (default: all but t)");
  s->add_option("--rate", args->rate_hz, "sample rate (Hz); default: from the timestamps");
  s->add_option("--taus", args->taus, "octave | decade | all | <n>-per-decade")->capture_default_str();
  s->add_option("--gyro-unit", args->gyro_unit, "unit of the g* columns: rad/s, deg/s, deg/h")->capture_default_str();
  s->add_option("--accel-unit", args->accel_unit, "unit of the a* columns: m/s^2, g, mg, ug")->capture_default_str();
  s->add_option("--kalibr", args->kalibr, "also write a Kalibr-style imu.yaml");
  s->add_flag("--resample", args->resample, "resample non-uniform timestamps linearly onto a uniform grid");
  s->add_option("--jitter-tolerance", args->jitter_tolerance, "allowed timestamp jitter (fraction of the interval)")
      ->capture_default_str();
  s->add_option("--threads", args->threads, "worker threads (0: all cores)")->capture_default_str();
  s->add_flag("--quiet", args->quiet, "no progress bar");
  s->add_flag("--force", args->force, "overwrite existing output files");
  s->callback([args] { Run(*args); });
}

}  // namespace strapcal::cli
