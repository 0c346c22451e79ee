// Guided field calibration: sources, the live simulator, the live session (field_session.hpp).
#include "strapcal/field_session.hpp"

#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <termios.h>
#include <unistd.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/compare.hpp"
#include "strapcal/error.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/report.hpp"
#include "strapcal/session.hpp"
#include "strapcal/simulator.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double NowMs() {
  return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
}

json Vec(const Eigen::Vector3d& v) { return json::array({v(0), v(1), v(2)}); }
Eigen::Vector3d VecFrom(const json& j) { return {j.at(0).get<double>(), j.at(1).get<double>(), j.at(2).get<double>()}; }
json Mat(const Eigen::Matrix3d& m) {
  json a = json::array();
  for (int i = 0; i < 3; ++i) a.push_back(json::array({m(i, 0), m(i, 1), m(i, 2)}));
  return a;
}
double Finite(double x) { return std::isfinite(x) ? x : -1; }  // JSON has no inf: -1 = unseen

// Writes all of `s` to fd (a file in DIR): a short write is retried.
void WriteAll(int fd, const std::string& s) {
  std::size_t done = 0;
  while (done < s.size()) {
    const ssize_t n = ::write(fd, s.data() + done, s.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw Error(fmt::format("cannot write: {}", std::strerror(errno)));
    }
    done += static_cast<std::size_t>(n);
  }
}

speed_t BaudConstant(int baud) {
  static const std::pair<int, speed_t> kRates[] = {
      {50, B50},         {75, B75},         {110, B110},       {134, B134},       {150, B150},
      {200, B200},       {300, B300},       {600, B600},       {1200, B1200},     {1800, B1800},
      {2400, B2400},     {4800, B4800},     {9600, B9600},     {19200, B19200},   {38400, B38400},
      {57600, B57600},   {115200, B115200}, {230400, B230400}, {460800, B460800}, {500000, B500000},
      {576000, B576000}, {921600, B921600}, {1000000, B1000000}, {1152000, B1152000}, {1500000, B1500000},
      {2000000, B2000000}, {2500000, B2500000}, {3000000, B3000000}, {3500000, B3500000}, {4000000, B4000000}};
  std::string list;  // labels of the live runs' steps are not used
  for (const auto& [r, c] : kRates) {
    if (r == baud) return c;
    list += (list.empty() ? "" : ", ") + std::to_string(r);
  }
  throw UsageError(fmt::format("invalid option: baud = {}; expected one of {}", baud, list));
}

void MakeRaw(int fd, const std::string& name, std::optional<speed_t> speed) {
  termios tio{};
  if (tcgetattr(fd, &tio) != 0)
    throw Error(fmt::format("{}: not a serial device ({}); give a tty such as /dev/ttyUSB0", name, std::strerror(errno)));
  cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~(CSTOPB | PARENB | CRTSCTS);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (speed) {
    cfsetispeed(&tio, *speed);
    cfsetospeed(&tio, *speed);
  }
  if (tcsetattr(fd, TCSANOW, &tio) != 0)
    throw Error(fmt::format("{}: cannot set raw mode: {}", name, std::strerror(errno)));
}

// A header line: some field is not a number.
bool LooksLikeHeader(std::string_view line) {
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ',' || line[i] == ';' || line[i] == '\t' || line[i] == ' ')) ++i;
    std::size_t j = i;
    while (j < line.size() && line[j] != ',' && line[j] != ';' && line[j] != '\t' && line[j] != ' ') ++j;
    if (j > i) {
      const std::string f(line.substr(i, j - i));
      char* end = nullptr;
      std::strtod(f.c_str(), &end);
      if (end != f.c_str() + f.size()) return true;
    }
    i = j;
  }
  return false;
}

constexpr const char* kStateFile = "field_state.json";

// A message about bytes from a device: non-printable and non-ASCII bytes as \xNN.
std::string Printable(std::string_view s) {
  std::string o;
  for (unsigned char c : s) o += c >= 0x20 && c < 0x7f ? std::string(1, static_cast<char>(c)) : fmt::format("\\x{:02x}", c);
  return o;
}

}  // namespace

// ---- Sources ------------------------------------------------------------------------------------

int OpenSerialPort(const std::string& device, int baud) {
  const speed_t speed = BaudConstant(baud);
  const int fd = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0)
    throw Error(fmt::format("{}: cannot open: {}{}", device, std::strerror(errno),
                            errno == EACCES ? " (add yourself to the dialout group)" : ""));
  try {
    MakeRaw(fd, device, speed);
  } catch (...) {
    ::close(fd);
    throw;
  }
  return fd;
}

PseudoTerminal OpenPseudoTerminal() {
  PseudoTerminal p;
  char name[256] = {};
  if (openpty(&p.master, &p.slave, name, nullptr, nullptr) != 0)
    throw Error(fmt::format("cannot open a pseudo-terminal: {}", std::strerror(errno)));
  p.slave_name = name;
  MakeRaw(p.slave, p.slave_name, std::nullopt);
  fcntl(p.master, F_SETFD, FD_CLOEXEC);
  // Writers never block on a reader that is slow or gone: they retry, and can stop.
  fcntl(p.master, F_SETFL, fcntl(p.master, F_GETFL) | O_NONBLOCK);
  fcntl(p.slave, F_SETFD, FD_CLOEXEC);
  return p;
}

// ---- The live simulator ---------------------------------------------------------------------------

std::string LiveSimulatorOptions::Validate() const {
  if (!(rate_hz > 0 && rate_hz <= 100000)) return fmt::format("invalid option: rate = {} (Hz); expected in (0, 100000]", rate_hz);
  if (!(speed > 0 && speed <= 1000)) return fmt::format("invalid option: speed = {} (1); expected in (0, 1000]", speed);
  if (!(placement_error_deg >= 0 && placement_error_deg <= 10))
    return fmt::format("invalid option: placement_error_deg = {} (deg); expected in [0, 10]", placement_error_deg);
  return "";
}

LiveSimulator::LiveSimulator(const ImuPreset& imu, std::vector<Eigen::Matrix3d> attitudes, const Site& site,
                             const LiveSimulatorOptions& options, int fd, int start_run)
    : imu_(imu), att_(std::move(attitudes)), site_(site), o_(options), fd_(fd) {
  if (const std::string e = o_.Validate(); !e.empty()) throw UsageError(e);
  if (start_run < 0 || start_run > static_cast<int>(att_.size())) throw UsageError("live simulator: bad start run");
  run_ = requested_ = start_run;
  noise_ = MakeNoiseState();
  if (start_run > 0) ContinueDriftFromTruthFile();
  WriteTruth();
  thread_ = std::thread([this] { Loop(); });
}

LiveSimulator::~LiveSimulator() { Stop(); }

LiveDrift LiveSimulator::mean_drift() const {
  std::lock_guard<std::mutex> lock(drift_mu_);
  LiveDrift d;
  d.samples = drift_n_;
  if (drift_n_ > 0) {
    d.gyro = drift_sum_gyro_ / static_cast<double>(drift_n_);
    d.accel = drift_sum_accel_ / static_cast<double>(drift_n_);
  }
  return d;
}

std::string LiveSimulator::TruthJson() const {
  const LiveDrift d = mean_drift();
  SimulationTruth tr;
  tr.imu = imu_.truth;
  tr.site = site_;
  tr.seed = o_.seed;
  tr.gyro_session_bias = imu_.truth.gyro.bias + d.gyro;
  tr.accel_session_bias = imu_.truth.accel.bias + d.accel;
  nlohmann::json j = nlohmann::json::parse(TruthToJson(tr, o_.truth_procedure));
  // The sums behind the mean, for a simulator resumed on this file (ContinueDriftFromTruthFile).
  j["live_drift"] = {{"seed", o_.seed},
                     {"placed_samples", d.samples},
                     {"gyro_mean_counts", {d.gyro(0), d.gyro(1), d.gyro(2)}},
                     {"accel_mean_counts", {d.accel(0), d.accel(1), d.accel(2)}}};
  return j.dump(2) + "\n";
}

void LiveSimulator::ContinueDriftFromTruthFile() {
  // A resumed session: the samples placed before the restart count, as the calibration keeps their captures.
  std::error_code ec;
  if (o_.truth_path.empty() || !fs::exists(o_.truth_path, ec)) return;
  try {
    const nlohmann::json j = nlohmann::json::parse(ReadFile(o_.truth_path));
    if (!j.contains("live_drift") || j["live_drift"].at("seed").get<std::uint64_t>() != o_.seed) return;
    const nlohmann::json& d = j["live_drift"];
    drift_n_ = d.at("placed_samples").get<std::size_t>();
    for (int i = 0; i < 3; ++i) {
      drift_sum_gyro_(i) = d.at("gyro_mean_counts").at(i).get<double>() * static_cast<double>(drift_n_);
      drift_sum_accel_(i) = d.at("accel_mean_counts").at(i).get<double>() * static_cast<double>(drift_n_);
    }
  } catch (const std::exception&) {  // not ours (another tool's file): start the mean afresh
    drift_n_ = 0;
    drift_sum_gyro_.setZero();
    drift_sum_accel_.setZero();
  }
}

void LiveSimulator::WriteTruth() const {
  if (o_.truth_path.empty()) return;
  WriteFileAtomic(o_.truth_path, TruthJson());
}

void LiveSimulator::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void LiveSimulator::Place(int k) {
  if (k < 0 || k >= static_cast<int>(att_.size()))
    throw UsageError(fmt::format("live simulator: no position {} (1 to {})", k + 1, att_.size()));
  requested_ = k + 1;
}

namespace {
struct RunInterrupted {};
}  // namespace

void LiveSimulator::Loop() {
  // The attitude "as unpacked": tilted so that no position's up axis is near it.
  const Eigen::Matrix3d rest = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 0.5).normalized()).toRotationMatrix();
  const double dt = 1.0 / o_.rate_hz;
  double t_base = 0;
  bool header = true;
  std::string buf;
  auto truth_written = std::chrono::steady_clock::now();
  // The thread must not end on a full disk: the truth file keeps its last good version.
  bool truth_warned = false;
  auto WriteTruthLogged = [&] {
    try {
      WriteTruth();
    } catch (const std::exception& e) {
      if (!truth_warned) std::fprintf(stderr, "strapcal: live simulator: %s\n", e.what());
      truth_warned = true;
    }
  };
  while (!stop_) {
    const int r = requested_;
    run_ = r;
    Procedure p;
    p.name = fmt::format("live run {}", r);
    p.steps.resize(2);
    ProcedureStep& a = p.steps[0];
    ProcedureStep& b = p.steps[1];
    a.c_b_n = r <= 1 ? rest : att_[r - 2];
    b.c_b_n = r == 0 ? rest : att_[r - 1];
    a.duration_s = 0.5;
    b.duration_s = 1e7;  // until the operator moves the unit again
    SimulationOptions so;
    so.seed = o_.seed * 7919 + static_cast<std::uint64_t>(r) + 1;
    so.rate_hz = o_.rate_hz;
    so.placement_error_deg = o_.placement_error_deg;
    so.dwell_s = 1;
    so.noise_state = noise_;
    auto wall0 = std::chrono::steady_clock::now();
    double sim0 = 0, t_last = -dt;
    auto flush = [&] {
      if (buf.empty()) return;
      std::size_t done = 0;
      while (done < buf.size() && !stop_) {
        const ssize_t n = ::write(fd_, buf.data() + done, buf.size() - done);
        if (n < 0 && errno == EINTR) continue;
        if (n < 0 && errno == EAGAIN) { std::this_thread::sleep_for(std::chrono::milliseconds(2)); continue; }
        if (n <= 0) { stop_ = true; break; }  // the other end is gone
        done += static_cast<std::size_t>(n);
      }
      buf.clear();
    };
    try {
      Simulate(imu_, p, site_, so,
               [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& acc, double) {
                 if (stop_ || requested_ != r) throw RunInterrupted{};
                 while (paused_ && !stop_) {
                   flush();
                   if (const auto now = std::chrono::steady_clock::now(); now - truth_written >= std::chrono::seconds(1)) {
                     truth_written = now;
                     WriteTruthLogged();
                   }
                   std::this_thread::sleep_for(std::chrono::milliseconds(10));
                   wall0 = std::chrono::steady_clock::now();
                   sim0 = t;
                 }
                 if (header) {
                   buf += "t,gx,gy,gz,ax,ay,az\n";
                   header = false;
                 }
                 buf += fmt::format("{:.6f},{},{},{},{},{},{}\n", t_base + t, g(0), g(1), g(2), acc(0), acc(1), acc(2));
                 ++lines_;
                 t_last = t;
                 if (r > 0 && LastNoiseSample(*noise_).static_step == 1) {  // at the placed position
                   const NoiseSample ns = LastNoiseSample(*noise_);
                   std::lock_guard<std::mutex> lock(drift_mu_);
                   drift_sum_gyro_ += ns.gyro_drift;
                   drift_sum_accel_ += ns.accel_drift;
                   ++drift_n_;
                 }
                 // Pace: sleep when ahead of the wall clock by more than 5 ms.
                 const double ahead_s =
                     (t - sim0) / o_.speed -
                     std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
                 if (ahead_s > 0.005 || buf.size() > 16384) {
                   flush();
                   if (ahead_s > 0.005) std::this_thread::sleep_for(std::chrono::duration<double>(ahead_s));
                 }
                 if (const auto now = std::chrono::steady_clock::now(); now - truth_written >= std::chrono::seconds(1)) {
                   truth_written = now;
                   WriteTruthLogged();
                 }
               },
               nullptr);
    } catch (const RunInterrupted&) {
    }
    flush();
    t_base += t_last + dt;
  }
  WriteTruthLogged();
}

Replayer::Replayer(const std::vector<std::string>& files, const ReaderOptions& reader, double speed, int fd)
    : rec_(ReadRecording(files, reader)), speed_(speed), fd_(fd) {
  if (!(speed > 0 && speed <= 1000)) throw UsageError(fmt::format("invalid option: speed = {} (1); expected in (0, 1000]", speed));
  thread_ = std::thread([this] {
    std::string buf = "t,gx,gy,gz,ax,ay,az\n";
    const auto wall0 = std::chrono::steady_clock::now();
    for (std::size_t i = 0; i < rec_.size() && !stop_; ++i) {
      const Eigen::Vector3d& g = rec_.gyro[i];
      const Eigen::Vector3d& a = rec_.accel[i];
      buf += fmt::format("{},{},{},{},{},{},{}\n", rec_.t[i], g(0), g(1), g(2), a(0), a(1), a(2));
      const double ahead = (rec_.t[i] - rec_.t[0]) / speed_ -
                           std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
      if (ahead > 0.005 || buf.size() > 16384 || i + 1 == rec_.size()) {
        std::size_t done = 0;
        while (done < buf.size() && !stop_) {
          const ssize_t n = ::write(fd_, buf.data() + done, buf.size() - done);
          if (n < 0 && (errno == EINTR || errno == EAGAIN)) { std::this_thread::sleep_for(std::chrono::milliseconds(2)); continue; }
          if (n <= 0) { stop_ = true; break; }
          done += static_cast<std::size_t>(n);
        }
        buf.clear();
        if (ahead > 0.005) std::this_thread::sleep_for(std::chrono::duration<double>(ahead));
      }
    }
    finished_ = true;
  });
}

Replayer::~Replayer() { Stop(); }
void Replayer::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

ReaderOptions ReplayReaderOptions(const ReaderOptions& reader) {
  ReaderOptions o = ImuCsvReaderOptions();
  o.gyro_unit = reader.gyro_unit == ValueUnit::kCounts ? ValueUnit::kCounts : ValueUnit::kRadPerS;
  o.accel_unit = reader.accel_unit == ValueUnit::kCounts ? ValueUnit::kCounts : ValueUnit::kMPerS2;
  return o;
}

// ---- Options and small helpers --------------------------------------------------------------------

std::string FieldOptions::Validate() const {
  if (!(settle_s > 0 && settle_s <= 60)) return fmt::format("invalid option: settle_s = {} (s); expected in (0, 60]", settle_s);
  if (!(min_dwell_s >= settle_s && min_dwell_s <= 86400))
    return fmt::format("invalid option: dwell = {} (s); expected in [settle {} s, 86400]", min_dwell_s, settle_s);
  if (!(accel_target_ug >= 0)) return fmt::format("invalid option: accel_target = {} (ug); expected >= 0", accel_target_ug);
  if (!(gyro_target_dph >= 0)) return fmt::format("invalid option: gyro_target = {} (deg/h); expected >= 0", gyro_target_dph);
  if (!(still_factor > 1)) return fmt::format("invalid option: still_factor = {} (1); expected > 1", still_factor);
  if (!(attitude_tolerance_deg > 0 && attitude_tolerance_deg <= 45))
    return fmt::format("invalid option: attitude_tolerance = {} (deg); expected in (0, 45]", attitude_tolerance_deg);
  if (!(stream_timeout_s > 0)) return fmt::format("invalid option: stream_timeout = {} (s); expected > 0", stream_timeout_s);
  return "";
}

double RequiredDwell(const FieldOptions& o, const ImuModel& spec) {
  double T = o.min_dwell_s;
  for (int i = 0; i < 3; ++i) {
    if (o.accel_target_ug > 0) {
      const double s = spec.accel.white_noise_density(i) / (o.accel_target_ug * 1e-6 * units::kStandardGravity);
      T = std::max(T, s * s);
    }
    if (o.gyro_target_dph > 0) {
      const double s = spec.gyro.white_noise_density(i) / (o.gyro_target_dph * units::kDeg / 3600.0);
      T = std::max(T, s * s);
    }
  }
  return T;
}

std::string SafePathIn(const std::string& dir, const std::string& name) {
  bool ok = !name.empty() && name.size() <= 100 && name[0] != '.';
  for (char c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.')) ok = false;
  if (!ok)
    throw UsageError(fmt::format("refused name \"{}\": expected 1 to 100 letters, digits, '-', '_' or '.', "
                                 "not starting with '.' (a file inside the work folder)",
                                 name.substr(0, 100)));
  const fs::path base = fs::weakly_canonical(dir);
  const fs::path p = fs::weakly_canonical(base / name);
  if (p.parent_path() != base) throw UsageError(fmt::format("refused name \"{}\": outside the work folder", name));
  return p.string();
}

// ---- The session ----------------------------------------------------------------------------------

FieldSession::FieldSession(std::string workdir, FieldSetup setup) : dir_(std::move(workdir)), s_(std::move(setup)) {
  if (const std::string e = s_.options.Validate(); !e.empty()) throw UsageError(e);
  if (const std::string e = s_.calibrate.Validate(); !e.empty()) throw UsageError(e);
  std::error_code ec;
  fs::create_directories(dir_, ec);
  if (!fs::is_directory(dir_)) throw Error(fmt::format("{}: cannot create the work folder: {}", dir_, ec.message()));
  for (const ProcedureStep& st : s_.procedure.steps) {
    if (st.kind != ProcedureStep::Kind::kStatic) continue;
    FieldPosition p;
    p.label = st.label;
    p.c_b_n = st.c_b_n;
    pos_.push_back(p);
  }
  if (pos_.empty()) throw Error(fmt::format("procedure \"{}\" has no static positions", s_.procedure.name));
  dwell_s_ = RequiredDwell(s_.options, s_.prior);
  // A resumed folder keeps its truth file: the live simulator continues its mean drift from it.
  if (s_.truth && !(fs::exists(fs::path(dir_) / kStateFile) && fs::exists(fs::path(dir_) / "truth.json"))) {
    SimulationTruth tr;
    tr.imu = *s_.truth;
    tr.site = s_.site;
    tr.seed = 0;
    // The turn-on bias until a live simulator (LiveSimulatorOptions::truth_path) rewrites it with its drift.
    tr.gyro_session_bias = s_.truth->gyro.bias;
    tr.accel_session_bias = s_.truth->accel.bias;
    WriteFileAtomic((fs::path(dir_) / "truth.json").string(), TruthToJson(tr, s_.procedure.name));
  }
  LoadState();
  OpenFiles();
  SaveState();
}

FieldSession::~FieldSession() {
  if (rec_fd_ >= 0) ::close(rec_fd_);
  if (raw_fd_ >= 0) ::close(raw_fd_);
}

void FieldSession::OpenFiles() {
  const std::string rec = (fs::path(dir_) / "imu.csv").string();
  const bool exists = fs::exists(rec) && fs::file_size(rec) > 0;
  if (exists) {
    // Resume: drop a partial last line (a crash mid-write), find the last time.
    std::string text = ReadFile(rec);
    std::size_t end = text.rfind('\n');
    if (end == std::string::npos) end = 0; else ++end;
    if (end < text.size()) fs::resize_file(rec, end);
    text.resize(end);
    total_samples_ = static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
    if (total_samples_ > 0) --total_samples_;  // the header
    if (total_samples_ > 0) {
      const std::size_t b = text.rfind('\n', end >= 2 ? end - 2 : 0);
      last_t_ = std::strtod(text.c_str() + (b == std::string::npos ? 0 : b + 1), nullptr);
      have_last_ = true;
    }
  }
  rec_fd_ = ::open(rec.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (rec_fd_ < 0) throw Error(fmt::format("{}: cannot open for writing: {}", rec, std::strerror(errno)));
  if (!exists) WriteAll(rec_fd_, "t,gx,gy,gz,ax,ay,az\n");
  const std::string raw = (fs::path(dir_) / "raw.txt").string();
  raw_fd_ = ::open(raw.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (raw_fd_ < 0) throw Error(fmt::format("{}: cannot open for writing: {}", raw, std::strerror(errno)));
}

void FieldSession::LoadState() {
  const std::string file = (fs::path(dir_) / kStateFile).string();
  if (!fs::exists(file)) return;
  json j;
  try {
    j = json::parse(ReadFile(file));
    if (j.at("format") != "strapcal-field-state") throw Error("not a field state");
    if (j.at("procedure").get<std::string>() != s_.procedure.name || j.at("positions").size() != pos_.size())
      throw Error(fmt::format("{}: holds a session of procedure \"{}\" ({} positions), not \"{}\" ({}); "
                              "use another --workdir or the same --procedure",
                              file, j.at("procedure").get<std::string>(), j.at("positions").size(), s_.procedure.name,
                              pos_.size()));
    for (std::size_t i = 0; i < pos_.size(); ++i) {
      const json& p = j["positions"][i];
      FieldPosition& q = pos_[i];
      q.done = p.at("done").get<bool>();
      if (q.done) {
        q.start_s = p.at("start_s").get<double>();
        q.end_s = p.at("end_s").get<double>();
        q.samples = p.at("samples").get<std::size_t>();
        q.gyro_mean = VecFrom(p.at("gyro_mean"));
        q.accel_mean = VecFrom(p.at("accel_mean"));
        q.forced = p.value("forced", false);
      }
    }
    current_ = j.at("current").get<int>();
    sim_placed_ = j.value("sim_placed", -1);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(fmt::format("{}: not a strapcal field state ({}); use another --workdir", file, e.what()));
  }
  notice_ = fmt::format("resumed: {} of {} positions done", current_, pos_.size());
}

void FieldSession::SaveState() const {
  json j;
  j["format"] = "strapcal-field-state";
  j["version"] = 1;
  j["procedure"] = s_.procedure.name;
  j["source"] = s_.source_name;
  j["current"] = current_;
  j["sim_placed"] = sim_placed_;
  j["dwell_s"] = dwell_s_;
  j["positions"] = json::array();
  for (const FieldPosition& p : pos_) {
    json q{{"label", p.label}, {"done", p.done}, {"c_b_n", Mat(p.c_b_n)}};
    if (p.done) {
      q["start_s"] = p.start_s;
      q["end_s"] = p.end_s;
      q["samples"] = p.samples;
      q["gyro_mean"] = Vec(p.gyro_mean);
      q["accel_mean"] = Vec(p.accel_mean);
      q["forced"] = p.forced;
    }
    j["positions"].push_back(q);
  }
  WriteFileAtomic((fs::path(dir_) / kStateFile).string(), j.dump(1) + "\n");
}

void FieldSession::FeedText(std::string_view chunk, double arrival_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  last_arrival_ms_ = arrival_ms;
  if (stalled_) {
    stalled_ = false;
    notice_ = "the stream is back";
  }
  std::string raw(chunk);
  std::size_t b = 0;
  std::string rec;
  while (b < chunk.size()) {
    const std::size_t e = chunk.find('\n', b);
    if (e == std::string_view::npos) {
      partial_.append(chunk.substr(b));
      if (partial_.size() > 4096) {  // no newline in 4 KB: garbage or a wrong baud rate
        ++bad_;
        errors_.push_back(fmt::format("stream: no end of line in {} bytes (wrong baud rate or not a text stream?); "
                                      "dropped",
                                      partial_.size()));
        partial_.clear();
      }
      break;
    }
    std::string line = partial_;
    line.append(chunk.substr(b, e - b));
    partial_.clear();
    b = e + 1;
    ProcessLine(line, arrival_ms);
  }
  if (errors_.size() > 50) errors_.erase(errors_.begin(), errors_.end() - 50);
  try {
    WriteAll(raw_fd_, raw);
  } catch (const Error& e) {
    errors_.push_back(std::string("raw.txt: ") + e.what());
  }
}

void FieldSession::ProcessLine(std::string_view line, double arrival_ms) {
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.remove_suffix(1);
  while (!line.empty() && line.front() == ' ') line.remove_prefix(1);
  if (line.empty()) return;
  if (s_.reader.comment_chars.find(line.front()) != std::string::npos) return;
  if (!header_decided_) {
    header_decided_ = true;
    if (s_.reader.header.value_or(true) && LooksLikeHeader(line)) {
      header_ = std::string(line);
      return;
    }
  }
  if (!header_.empty() && line == header_) return;  // a source restarted and sent its header again
  ReaderOptions ro = s_.reader;
  ro.header = !header_.empty();
  ro.skip_bad_lines = false;
  ro.format = RecordingFormat::kTable;
  InMemoryFile f{s_.source_name, (header_.empty() ? "" : header_ + "\n") + std::string(line) + "\n"};
  Sample smp;
  try {
    RecordingReader r(std::vector<InMemoryFile>{f}, ro);
    if (!r.Next(&smp)) throw Error("no sample in the line");
  } catch (const std::exception& e) {
    ++bad_;
    errors_.push_back(Printable(fmt::format("stream line {}: {} (line: \"{}\"); skipped, the samples so far are kept",
                                            lines_ok_ + bad_, e.what(), std::string(line.substr(0, 80)))));
    return;
  }
  if (!ro.HasTimeColumn()) smp.t = static_cast<double>(lines_ok_) / ro.rate_hz;
  ++lines_ok_;
  Ingest(smp.t, smp.gyro, smp.accel, arrival_ms);
}

void FieldSession::Ingest(double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double arrival_ms) {
  // Times to the microsecond, as written, so that windows select the samples they name.
  double tr = std::round((t + offset_) * 1e6) / 1e6;
  if (have_last_ && !(tr > last_t_)) {
    // The device's clock restarted (a resumed session, a reset): continue the recording's time.
    offset_ = std::round((last_t_ + 1.0 / s_.rate_hz - t) * 1e6) / 1e6;
    tr = std::round((t + offset_) * 1e6) / 1e6;
    if (!(tr > last_t_)) tr = last_t_ + 1e-6;
    win_.clear();
  }
  last_t_ = tr;
  have_last_ = true;
  ++total_samples_;
  try {
    WriteAll(rec_fd_, fmt::format("{:.6f},{},{},{},{},{},{}\n", tr, g(0), g(1), g(2), a(0), a(1), a(2)));
  } catch (const Error& e) {
    errors_.push_back(std::string("imu.csv: ") + e.what());
  }
  LiveSample s{++seq_, tr, g, a, arrival_ms};
  live_.push_back(s);
  while (live_.size() > 30000) live_.pop_front();
  win_.push_back(s);
  while (!win_.empty() && win_.front().t < tr - s_.options.settle_s) win_.pop_front();
  UpdateDetector();

  if (current_ >= static_cast<int>(pos_.size())) return;
  FieldPosition& p = pos_[current_];
  const bool ok = still_ && (in_attitude_ || forced_);
  if (!capturing_ && ok) {
    capturing_ = true;
    cap_start_ = tr;
    cap_n_ = 0;
    cap_g_.setZero();
    cap_a_.setZero();
    cap_ref_g_ = g;
    cap_ref_a_ = a;
    notice_ = fmt::format("capture of {} started", p.label);
  }
  if (!capturing_) return;
  if (!ok) {
    capturing_ = false;
    notice_ = fmt::format("capture of {} interrupted: the unit moved{}; it restarts when the unit is still",
                          p.label, in_attitude_ || forced_ ? "" : " away from the attitude");
    return;
  }
  cap_g_ += g - cap_ref_g_;
  cap_a_ += a - cap_ref_a_;
  ++cap_n_;
  cap_last_ = tr;
  if (tr - cap_start_ >= dwell_s_) {
    p.done = true;
    p.start_s = cap_start_;
    p.end_s = tr;
    p.samples = cap_n_;
    p.gyro_mean = cap_ref_g_ + cap_g_ / static_cast<double>(cap_n_);
    p.accel_mean = cap_ref_a_ + cap_a_ / static_cast<double>(cap_n_);
    p.forced = forced_;
    capturing_ = false;
    forced_ = false;
    ++current_;
    notice_ = fmt::format("capture of {} done ({} samples)", p.label, p.samples);
    try {
      SaveState();
    } catch (const Error& e) {
      errors_.push_back(e.what());
    }
  }
}

void FieldSession::UpdateDetector() {
  if (win_.size() < 3 || win_.back().t - win_.front().t < 0.9 * s_.options.settle_s) {
    still_ = false;
    return;
  }
  const double n = static_cast<double>(win_.size());
  Eigen::Vector3d mg = Eigen::Vector3d::Zero(), ma = Eigen::Vector3d::Zero();
  for (const LiveSample& s : win_) {
    mg += s.gyro - win_.front().gyro;
    ma += s.accel - win_.front().accel;
  }
  mg /= n;
  ma /= n;
  Eigen::Vector3d vg = Eigen::Vector3d::Zero(), va = Eigen::Vector3d::Zero();
  for (const LiveSample& s : win_) {
    vg += (s.gyro - win_.front().gyro - mg).cwiseAbs2();
    va += (s.accel - win_.front().accel - ma).cwiseAbs2();
  }
  vg /= n - 1;
  va /= n - 1;
  ma += win_.front().accel;
  const double rate = (n - 1) / (win_.back().t - win_.front().t);
  still_ = true;
  for (int i = 0; i < 3; ++i) {
    // The level the noise specification predicts for one sample (counts).
    const TriadModel& A = s_.prior.accel;
    const TriadModel& G = s_.prior.gyro;
    double pa = std::hypot(std::abs(A.scale_factor(i)) * A.white_noise_density(i) * std::sqrt(rate),
                           A.quantization_counts(i) / std::sqrt(12.0));
    if (!(pa > 0)) pa = 1e-3 * units::kStandardGravity * std::abs(A.scale_factor(i));  // no specification: 1 mg
    noise_ratio_(i) = std::sqrt(va(i)) / pa;
    if (noise_ratio_(i) > s_.options.still_factor) still_ = false;
    const double pg = std::hypot(std::abs(G.scale_factor(i)) * G.white_noise_density(i) * std::sqrt(rate),
                                 G.quantization_counts(i) / std::sqrt(12.0));
    gyro_noise_ratio_(i) = pg > 0 ? std::sqrt(vg(i)) / pg : 0;
    if (pg > 0 && gyro_noise_ratio_(i) > s_.options.still_factor) still_ = false;
  }
  const Eigen::Vector3d f = s_.prior.accel.Input(ma);
  up_measured_ = f.normalized();
  in_attitude_ = false;
  up_error_deg_ = 180;
  recognised_.clear();  // which position's attitude the unit is in, whichever it is
  for (const FieldPosition& p : pos_) {
    const Eigen::Vector3d up = p.c_b_n.row(2).transpose();
    if (std::acos(std::clamp(up.dot(up_measured_), -1.0, 1.0)) / units::kDeg < s_.options.attitude_tolerance_deg)
      recognised_ = p.label;
  }
  if (current_ < static_cast<int>(pos_.size())) {
    const Eigen::Vector3d up = pos_[current_].c_b_n.row(2).transpose();
    up_error_deg_ = std::acos(std::clamp(up.dot(up_measured_), -1.0, 1.0)) / units::kDeg;
    const double g = f.norm() / s_.site.gravity_mps2;
    in_attitude_ = up_error_deg_ < s_.options.attitude_tolerance_deg && g > 0.8 && g < 1.25;
  }
}

void FieldSession::SourceError(const std::string& message) {
  std::lock_guard<std::mutex> lock(mu_);
  source_failed_ = true;
  capturing_ = false;
  errors_.push_back(message + fmt::format("; the {} samples recorded so far are kept in {}", total_samples_,
                                          (fs::path(dir_) / "imu.csv").string()));
}

void FieldSession::Tick(double wall_ms) {
  std::lock_guard<std::mutex> lock(mu_);
  if (stalled_ || last_arrival_ms_ == 0) return;
  const double idle_s = (wall_ms - last_arrival_ms_) / 1000.0;
  if (idle_s > s_.options.stream_timeout_s) {
    stalled_ = true;
    capturing_ = false;
    still_ = false;
    errors_.push_back(fmt::format("the stream stopped: no data for {:.1f} s from {}; check the cable and the device; "
                                  "the {} samples recorded so far are kept",
                                  idle_s, s_.source_name, total_samples_));
  }
}

void FieldSession::ForceStart() {
  std::lock_guard<std::mutex> lock(mu_);
  if (current_ >= static_cast<int>(pos_.size())) throw UsageError("every position is done already");
  forced_ = true;
  notice_ = fmt::format("capture of {} forced: it starts when the unit is still", pos_[current_].label);
}

void FieldSession::RedoCurrent() {
  std::lock_guard<std::mutex> lock(mu_);
  capturing_ = false;
  forced_ = false;
}

void FieldSession::NoteSimPlaced(int k) {
  std::lock_guard<std::mutex> lock(mu_);
  sim_placed_ = k;
  SaveState();
}

int FieldSession::SimResumeRun() const {
  std::lock_guard<std::mutex> lock(mu_);
  return sim_placed_ + 1;
}

std::size_t FieldSession::samples() const {
  std::lock_guard<std::mutex> lock(mu_);
  return total_samples_;
}
std::size_t FieldSession::bad_lines() const {
  std::lock_guard<std::mutex> lock(mu_);
  return bad_;
}
int FieldSession::current() const {
  std::lock_guard<std::mutex> lock(mu_);
  return current_;
}

std::string FieldSession::StatusJson() const {
  std::lock_guard<std::mutex> lock(mu_);
  json j;
  j["procedure"] = s_.procedure.name;
  j["source"] = s_.source_name;
  j["simulated"] = s_.simulated;
  j["site"] = {{"latitude_deg", s_.site.latitude_deg},
               {"height_m", s_.site.height_m},
               {"gravity_mps2", s_.site.gravity_mps2},
               {"gravity_measured", s_.site.gravity_measured},
               {"earth_rate_dph", s_.site.earth_rate_radps / units::kDeg * 3600.0},
               {"earth_rate_horizontal_dph", s_.site.earth_rate_radps * std::cos(s_.site.latitude_deg * units::kDeg) /
                                                 units::kDeg * 3600.0},
               {"earth_rate_vertical_dph", s_.site.earth_rate_radps * std::sin(s_.site.latitude_deg * units::kDeg) /
                                               units::kDeg * 3600.0}};
  j["imu"] = s_.prior.name;
  j["current"] = current_;
  j["count"] = pos_.size();
  j["dwell_s"] = dwell_s_;
  j["samples"] = total_samples_;
  j["bad_lines"] = bad_;
  j["still"] = still_;
  j["in_attitude"] = in_attitude_;
  j["recognised"] = recognised_;
  j["up_error_deg"] = up_error_deg_;
  j["up_measured"] = Vec(up_measured_);
  j["noise_ratio_accel"] = Vec(noise_ratio_);
  j["noise_ratio_gyro"] = Vec(gyro_noise_ratio_);
  j["still_factor"] = s_.options.still_factor;
  j["capturing"] = capturing_;
  j["forced"] = forced_;
  j["captured_s"] = capturing_ ? cap_last_ - cap_start_ : 0.0;
  j["stalled"] = stalled_;
  j["source_failed"] = source_failed_;
  j["notice"] = notice_;
  j["errors"] = errors_;
  j["last_t"] = have_last_ ? last_t_ : 0.0;
  j["sim_placed"] = sim_placed_;
  j["last_result"] = last_result_;
  // Messages quote bytes from the device: never let one make the status unreadable.
  j["positions"] = json::array();
  for (std::size_t i = 0; i < pos_.size(); ++i) {
    const FieldPosition& p = pos_[i];
    const double got = p.done ? p.end_s - p.start_s
                              : (static_cast<int>(i) == current_ && capturing_ ? cap_last_ - cap_start_ : 0.0);
    j["positions"].push_back({{"label", p.label},
                              {"done", p.done},
                              {"c_b_n", Mat(p.c_b_n)},
                              {"orientation", LettersFromOrientation(p.c_b_n, 1e-9).value_or("")},
                              {"captured_s", got},
                              {"remaining_s", p.done ? 0.0 : std::max(0.0, dwell_s_ - got)},
                              {"forced", p.forced}});
  }
  return j.dump(-1, ' ', false, json::error_handler_t::replace);
}

std::string FieldSession::SamplesJson(std::uint64_t after, std::size_t max) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = std::upper_bound(live_.begin(), live_.end(), after,
                             [](std::uint64_t v, const LiveSample& s) { return v < s.seq; });
  if (static_cast<std::size_t>(live_.end() - it) > max) it = live_.end() - static_cast<long>(max);
  std::string out = fmt::format("{{\"last\":{},\"arrival_ms\":{:.1f},\"send_ms\":{:.1f}", seq_,
                                live_.empty() ? 0.0 : live_.back().arrival_ms, NowMs());
  const char* names[] = {"t", "gx", "gy", "gz", "ax", "ay", "az"};
  for (int c = 0; c < 7; ++c) {
    out += fmt::format(",\"{}\":[", names[c]);
    bool first = true;
    for (auto k = it; k != live_.end(); ++k) {
      const double v = c == 0 ? k->t : c < 4 ? k->gyro(c - 1) : k->accel(c - 4);
      if (!first) out += ',';
      out += fmt::format("{}", v);
      first = false;
    }
    out += "]";
  }
  return out + "}";
}

std::vector<PositionMean> FieldSession::DoneMeans() const {
  std::vector<PositionMean> m;
  for (const FieldPosition& p : pos_) {
    if (!p.done) continue;
    PositionMean q;
    q.label = p.label;
    q.start_s = p.start_s;
    q.end_s = p.end_s;
    q.n_samples = p.samples;
    q.gyro = p.gyro_mean;
    q.accel = p.accel_mean;
    q.c_b_n = p.c_b_n;
    m.push_back(q);
  }
  return m;
}

std::string FieldSession::GeometryJson() const {
  std::lock_guard<std::mutex> lock(mu_);
  return GeometryLocked();
}

std::string FieldSession::GeometryLocked() const {
  // The design check of the norm methods (AnalyzeDesign) on the positions done, and
  // on them plus each candidate position, with outputs the prior predicts for it.
  NormOptions no;
  no.model = s_.calibrate.model.empty() || !IsNormMethod(s_.calibrate.method) ? NormModel::kM6
                                                                             : ParseNormModel(s_.calibrate.model);
  const std::vector<PositionMean> done = DoneMeans();
  std::vector<std::pair<std::string, Eigen::Matrix3d>> cand;
  for (const FieldPosition& p : pos_)
    if (!p.done) cand.push_back({p.label, p.c_b_n});
  // The 26 attitudes of a cube (faces, edges, corners up), headings irrelevant to the norm.
  for (int x = -1; x <= 1; ++x)
    for (int y = -1; y <= 1; ++y)
      for (int z = -1; z <= 1; ++z) {
        if (!x && !y && !z) continue;
        const Eigen::Vector3d up = Eigen::Vector3d(x, y, z).normalized();  // body axis to point up
        const Eigen::Matrix3d c = Eigen::Quaterniond::FromTwoVectors(up, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        cand.push_back({fmt::format("{}{}{} up", x < 0 ? "-x" : x > 0 ? "+x" : "", y < 0 ? "-y" : y > 0 ? "+y" : "",
                                    z < 0 ? "-z" : z > 0 ? "+z" : ""),
                        c});
      }
  json out;
  out["done"] = done.size();
  for (Sensor sensor : {Sensor::kAccel, Sensor::kGyro}) {
    const bool gyro = sensor == Sensor::kGyro;
    const TriadModel& pr = gyro ? s_.prior.gyro : s_.prior.accel;
    const double R = gyro ? s_.site.earth_rate_radps : s_.site.gravity_mps2;
    auto predicted = [&](const std::string& label, const Eigen::Matrix3d& c) {
      PositionMean q;
      q.label = label;
      const Eigen::Vector3d f = c.transpose() * s_.site.SpecificForceEnu();
      const Eigen::Vector3d w = c.transpose() * s_.site.EarthRateEnu();
      q.accel = s_.prior.accel.Output(f, Eigen::Vector3d::Zero());
      q.gyro = s_.prior.gyro.Output(w, f);
      q.c_b_n = c;
      return q;
    };
    json t;
    auto worst = [](const DesignAnalysis& d, int* at) {
      double w = 0;
      for (int i = 0; i < d.dilution.size(); ++i) {
        const double v = std::isfinite(d.dilution(i)) ? d.dilution(i) : 1e300;
        if (v > w) { w = v; if (at) *at = i; }
      }
      return w;
    };
    DesignAnalysis now;
    bool have = false;
    if (!done.empty()) {
      try {
        now = AnalyzeDesign(sensor, done, R, pr, no);
        have = true;
      } catch (const std::exception& e) {
        t["error"] = e.what();
      }
    }
    int weakest = -1;
    if (have) {
      t["parameters"] = now.parameter_names;
      json d = json::array();
      for (int i = 0; i < now.dilution.size(); ++i) d.push_back(Finite(now.dilution(i)));
      t["dilution"] = d;
      t["rank"] = now.rank;
      t["n_parameters"] = now.n_parameters;
      t["message"] = now.message;
      worst(now, &weakest);
      if (weakest >= 0) t["weakest"] = now.parameter_names[weakest];
    }
    // Next position: the candidate that most lowers the weakest dilution after adding it.
    double best = 1e301;
    std::string best_label;
    double best_value = 0;
    for (const auto& [label, c] : cand) {
      std::vector<PositionMean> trial = done;
      trial.push_back(predicted(label, c));
      try {
        const DesignAnalysis d = AnalyzeDesign(sensor, trial, R, pr, no);
        const double v = weakest >= 0 && d.dilution.size() > weakest
                             ? (std::isfinite(d.dilution(weakest)) ? d.dilution(weakest) : 1e300)
                             : worst(d, nullptr);
        // Rank first: a candidate that adds rank beats any finite improvement.
        const double score = v - 1e-3 * d.rank;
        if (score < best) {
          best = score;
          best_label = label;
          best_value = v;
        }
      } catch (const std::exception&) {
      }
    }
    t["next"] = best_label;
    t["next_dilution"] = Finite(best_value >= 1e299 ? INFINITY : best_value);
    out[gyro ? "gyro" : "accel"] = t;
  }
  return out.dump();
}

std::string FieldSession::CalibrateJson() {
  Session session;
  CalibrateOptions co;
  {
    std::lock_guard<std::mutex> lock(mu_);
    session.site = s_.site;
    session.sample_rate_hz = s_.rate_hz;
    session.imu_name = s_.prior.name;
    session.procedure = s_.procedure.name;
    session.nominal = s_.prior;
    session.gyro_unit = s_.reader.gyro_unit == ValueUnit::kCounts ? ValueUnit::kCounts : ValueUnit::kRadPerS;
    session.accel_unit = s_.reader.accel_unit == ValueUnit::kCounts ? ValueUnit::kCounts : ValueUnit::kMPerS2;
    session.notes.push_back("written by strapcal serve: the windows of the positions captured in the field");
    for (const FieldPosition& p : pos_) {
      if (!p.done) continue;
      SessionPosition q;
      q.label = p.label;
      q.c_b_n = p.c_b_n;
      q.orientation = LettersFromOrientation(p.c_b_n, 1e-9).value_or("");
      q.start_s = p.start_s;
      q.end_s = p.end_s;
      session.positions.push_back(q);
    }
    co = s_.calibrate;
  }
  const fs::path dir(dir_);
  // The recording grows while we calibrate: freeze the samples so far (whole lines: each is
  // written under the lock) in DIR/calibrated/, the session's folder with its own imu.csv.
  std::uint64_t bytes = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    bytes = fs::file_size(dir / "imu.csv");
  }
  const fs::path snap = dir / "calibrated";
  fs::create_directories(snap);
  {
    std::string text = ReadFile((dir / "imu.csv").string());
    text.resize(std::min<std::size_t>(text.size(), bytes));
    WriteFileAtomic((snap / "imu.csv").string(), text);
  }
  SaveSession(session, (snap / "session.json").string());
  SaveSession(session, (dir / "session.json").string());
  const Recording rec = ReadRecording({(snap / "imu.csv").string()}, SessionReaderOptions(session));
  CalibrationResult r = Calibrate(session, rec, co);
  r.source = snap.string();
  WriteFileAtomic((dir / "calibration.json").string(), ToJson(r));
  ReportInput in;
  in.title = fmt::format("strapcal field calibration: {} ({})", s_.prior.name, s_.procedure.name);
  in.results.push_back(r);
  in.sessions.push_back(snap.string());
  if (s_.truth) {  // with the session bias the live simulator wrote, when it did
    const fs::path tf = fs::path(dir_) / "truth.json";
    in.truth = fs::exists(tf) ? LoadTruthForComparison(tf.string()) : *s_.truth;
  }
  std::string report_error;
  try {
    WriteFileAtomic((dir / "report.html").string(), ReportHtml(in));
  } catch (const std::exception& e) {
    report_error = e.what();
  }
  json j;
  j["status"] = ToString(r.status);
  j["message"] = r.message;
  j["brief"] = r.BriefReport();
  j["full"] = r.FullReport();
  j["report"] = report_error.empty() ? "report.html" : "";
  j["report_error"] = report_error;
  j["positions"] = r.positions;
  {
    std::lock_guard<std::mutex> lock(mu_);
    last_result_ = ToString(r.status);
  }
  return j.dump();
}

std::string FieldSession::SaveToStore(const std::string& serial) {
  const fs::path dir(dir_);
  const fs::path store = s_.store_dir.empty() ? dir / "store" : fs::path(s_.store_dir);
  std::error_code ec;
  fs::create_directories(store, ec);
  const fs::path unit = SafePathIn(store.string(), serial);
  const std::string cal_file = (dir / "calibration.json").string();
  if (!fs::exists(cal_file)) throw UsageError("nothing to save: calibrate first");
  const CalibrationResult now = LoadCalibration(cal_file);
  if (!now.gyro && !now.accel) throw UsageError("nothing to save: the calibration has no estimate");
  fs::create_directories(unit, ec);
  std::time_t tt = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y-%m-%dT%H%M%SZ", &tm);
  std::string name = std::string(stamp) + ".json";
  for (int k = 2; fs::exists(unit / name); ++k) name = fmt::format("{}-{}.json", stamp, k);
  json j;
  j["serial"] = serial;
  j["saved"] = (unit / name).string();
  j["earlier"] = json::array();
  std::vector<fs::path> earlier;
  for (const auto& e : fs::directory_iterator(unit))
    if (e.path().extension() == ".json") earlier.push_back(e.path());
  std::sort(earlier.begin(), earlier.end());
  for (const fs::path& p : earlier) {
    json row{{"file", p.filename().string()}};
    try {
      const CalibrationResult old = LoadCalibration(p.string());
      const Comparison c = Compare({old, now}, {p.stem().string(), "now"}, std::nullopt);
      double worst = 0;
      json ch = json::array();
      for (const ComparisonChannel& k : c.channels)
        for (const ComparisonDifference& d : k.differences) {
          const std::string name = fmt::format("{}{}", k.sensor == Sensor::kGyro ? "g" : "a", "xyz"[k.axis]);
          ch.push_back({{"channel", name}, {"scale_factor_ppm", d.scale_factor_ppm},
                        {"scale_factor_sigma", d.scale_factor_sigma}, {"bias_eng", d.bias_eng},
                        {"bias_sigma", d.bias_sigma}});
          worst = std::max({worst, std::abs(d.scale_factor_sigma), std::abs(d.bias_sigma)});
        }
      row["channels"] = ch;
      row["max_sigma"] = worst;
    } catch (const std::exception& e) {
      row["error"] = e.what();
    }
    j["earlier"].push_back(row);
  }
  WriteFileAtomic((unit / name).string(), ReadFile(cal_file), false);
  return j.dump();
}

// ---- The reader thread ----------------------------------------------------------------------------

LineReader::LineReader(int fd, FieldSession* session, std::string name)
    : fd_(fd), session_(session), name_(std::move(name)) {
  thread_ = std::thread([this] { Loop(); });
}

LineReader::~LineReader() { Stop(); }

void LineReader::Stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void LineReader::Loop() {
  std::vector<char> buf(65536);
  while (!stop_) {
    pollfd p{fd_, POLLIN, 0};
    const int n = ::poll(&p, 1, 100);
    session_->Tick(NowMs());
    if (n < 0) {
      if (errno == EINTR) continue;
      session_->SourceError(fmt::format("{}: cannot wait for data: {}", name_, std::strerror(errno)));
      break;
    }
    if (n == 0) continue;
    if (p.revents & POLLIN) {
      const ssize_t r = ::read(fd_, buf.data(), buf.size());
      if (r > 0) {
        session_->FeedText(std::string_view(buf.data(), static_cast<std::size_t>(r)), NowMs());
        continue;
      }
      if (r < 0 && (errno == EAGAIN || errno == EINTR)) continue;
      session_->SourceError(fmt::format("{}: the device disappeared ({}); plug it in again and restart "
                                        "strapcal serve with the same --workdir to resume",
                                        name_, r == 0 ? "end of data" : std::strerror(errno)));
      break;
    }
    if (p.revents & (POLLHUP | POLLERR | POLLNVAL)) {
      session_->SourceError(fmt::format("{}: the device disappeared (hang-up); plug it in again and restart "
                                        "strapcal serve with the same --workdir to resume",
                                        name_));
      break;
    }
  }
  running_ = false;
}

}  // namespace strapcal
