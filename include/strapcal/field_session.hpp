#pragma once
/// @file field_session.hpp
/// Guided field calibration (the paper's host-computer interface): a live
/// session in a work folder that an operator walks through the positions of a
/// procedure while a live IMU streams text lines. Every source is a file
/// descriptor of lines (a serial port set up by termios, a pseudo-terminal fed
/// by the live simulator or by a replay), and every line goes through the one
/// reader (reader.hpp). Every sample is appended to DIR/imu.csv as it arrives
/// (raw lines to DIR/raw.txt), and DIR/field_state.json is written after each
/// step, so that `strapcal serve --workdir DIR` resumes where it stopped.
/// Capture is driven by the samples alone: once the accelerometers read the
/// next position's attitude (its up axis) and the unit is still, the capture
/// starts by itself and ends when the dwell reaches the accuracy asked for.
/// See docs/field_session.md.
#include <Eigen/Core>
#include <atomic>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/calibration_result.hpp"
#include "strapcal/earth.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/sensor_model.hpp"
#include "strapcal/simulator.hpp"

namespace strapcal {

// ---- Sources: file descriptors of text lines ----------------------------------------------------

/// Opens a serial device for reading lines: raw mode, 8N1, no flow control, at
/// `baud` (a rate of the Linux termios list, 50 to 4000000). Throws Error naming
/// the device (missing, not a terminal, permission) or UsageError for a rate not in the list.
int OpenSerialPort(const std::string& device, int baud);

/// A pseudo-terminal pair in raw mode: what is written to `master` (non-blocking)
/// is read from the slave device `slave_name` (as from a serial port), and back.
struct PseudoTerminal {
  int master = -1;
  int slave = -1;          ///< kept open by the owner so that the slave side does not hang up
  std::string slave_name;  ///< e.g. /dev/pts/7
};
/// Throws Error when no pseudo-terminal can be opened.
PseudoTerminal OpenPseudoTerminal();

/// Options of the live simulator.
struct LiveSimulatorOptions {
  std::uint64_t seed = 1;
  double rate_hz = 200;                ///< output rate (Hz)
  double speed = 1;                    ///< simulated seconds per wall-clock second (1 = real time)
  double placement_error_deg = 0.5;    ///< 1-sigma per axis of each placement by hand (deg)
  /// When not empty: the unit's truth.json, written at the start, then
  /// rewritten atomically at most once per wall-clock second while samples
  /// go out and once when the simulator stops, with session_bias = turn-on
  /// bias + mean_drift() (counts), and the mean with its sample count under
  /// "live_drift". A simulator started at a run > 0 (a resumed session)
  /// continues the mean of the file it finds there for the same seed.
  std::string truth_path;
  std::string truth_procedure;         ///< the procedure name written in truth.json
  std::string Validate() const;        ///< empty when valid
};

/// The mean bias drift (bias instability + random walk) of a live unit over
/// its samples at placed positions: every sample of a run k+1 >= 1 once the
/// unit rests at position k (not the move there, not the unpacked rest).
struct LiveDrift {
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   ///< (counts)
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  ///< (counts)
  std::size_t samples = 0;                          ///< samples it is the mean of; 0: none yet (the means are 0)
};

/// The simulator as a live IMU: writes strapcal imu.csv lines (a header first)
/// into `fd` at the pace of `speed`. Run 0 is the unit resting in an
/// attitude of no position (as unpacked); Place(k) is the operator moving it
/// to position k: run k+1 slews there from where it was and stays. The noise
/// (white noise, bias instability, random walk, quantization carry) is one
/// process across the runs, as in a real unit (SimulationOptions::noise_state):
/// a run's placement error depends on the seed and the run only, its drift on
/// everything the unit output before. A new LiveSimulator (a session resumed
/// after a crash) starts a new process from its seed and start run.
class LiveSimulator {
 public:
  /// `attitudes`: C_b^n of the procedure's positions. `start_run`: the run to
  /// start with (a resumed session's last placement + 1; 0 for a new one).
  LiveSimulator(const ImuPreset& imu, std::vector<Eigen::Matrix3d> attitudes, const Site& site,
                const LiveSimulatorOptions& options, int fd, int start_run = 0);
  ~LiveSimulator();
  LiveSimulator(const LiveSimulator&) = delete;
  LiveSimulator& operator=(const LiveSimulator&) = delete;
  /// Moves the unit to position k (0-based); throws UsageError for k out of range.
  void Place(int k);
  /// Stops writing (the thread ends); idempotent.
  void Stop();
  /// Stops writing and keeps the thread alive without output: a stream that stops.
  void Pause(bool paused) { paused_ = paused; }
  int run() const { return run_; }
  std::size_t lines_written() const { return lines_; }
  /// The mean drift so far over the samples at placed positions; thread-safe.
  LiveDrift mean_drift() const;
  /// truth.json text of the unit with session_bias = turn-on bias + mean_drift().
  std::string TruthJson() const;

 private:
  void Loop();
  void WriteTruth() const;  // to options.truth_path, if given
  void ContinueDriftFromTruthFile();
  ImuPreset imu_;
  std::vector<Eigen::Matrix3d> att_;
  Site site_;
  LiveSimulatorOptions o_;
  int fd_;
  std::atomic<int> run_{0};
  std::atomic<int> requested_{0};
  std::atomic<bool> stop_{false}, paused_{false};
  std::atomic<std::size_t> lines_{0};
  std::shared_ptr<SimulationNoiseState> noise_;  // the unit's noise, continued run after run
  mutable std::mutex drift_mu_;
  Eigen::Vector3d drift_sum_gyro_ = Eigen::Vector3d::Zero(), drift_sum_accel_ = Eigen::Vector3d::Zero();  // (counts)
  std::size_t drift_n_ = 0;
  std::thread thread_;
};

/// A recording replayed as a live stream: its samples (read with `reader`)
/// written as imu.csv lines (t, gx..az in the units read: counts, rad/s, m/s^2)
/// into `fd` at `speed` times real time. ReplayReaderOptions() reads them back.
class Replayer {
 public:
  Replayer(const std::vector<std::string>& files, const ReaderOptions& reader, double speed, int fd);
  ~Replayer();
  Replayer(const Replayer&) = delete;
  Replayer& operator=(const Replayer&) = delete;
  void Stop();
  bool finished() const { return finished_; }

 private:
  Recording rec_;
  double speed_;
  int fd_;
  std::atomic<bool> stop_{false}, finished_{false};
  std::thread thread_;
};
/// How to read what a Replayer writes for a recording read with `reader`.
ReaderOptions ReplayReaderOptions(const ReaderOptions& reader);

// ---- The session --------------------------------------------------------------------------------

/// How a field session captures positions.
struct FieldOptions {
  double settle_s = 1.0;          ///< the unit must be still this long before a capture starts (s)
  double min_dwell_s = 30;        ///< shortest capture per position (s)
  /// Accuracy asked for: 1-sigma of each position's accelerometer mean (ug)
  /// and gyro mean (deg/h) from white noise; the dwell is the longer of
  /// min_dwell_s and what these need (0 = not asked).
  double accel_target_ug = 0;
  double gyro_target_dph = 0;
  /// Still when every channel's sample std over settle_s is below this times
  /// the level the noise specification predicts (1).
  double still_factor = 3.0;
  /// The unit is in a position's attitude when its measured up axis is within this (deg).
  double attitude_tolerance_deg = 10;
  /// No sample for this long is shown as a stream that stopped (s).
  double stream_timeout_s = 2.0;
  std::string Validate() const;  ///< empty when valid, e.g. "invalid option: settle_s = 0 (s); expected > 0"
};

/// What a field session is set up with (from the command line).
struct FieldSetup {
  Procedure procedure;            ///< its static steps are the positions
  Site site;
  ImuModel prior;                 ///< nominal values and noise specification (counts)
  ReaderOptions reader;           ///< how to read the lines
  double rate_hz = 200;           ///< nominal sample rate (Hz), for time rebasing and rates
  std::string source_name;        ///< e.g. "/dev/ttyUSB0" or "simulator nav-fog (seed 1) via /dev/pts/3"
  bool simulated = false;         ///< the page offers "place the simulated unit"
  FieldOptions options;
  CalibrateOptions calibrate;     ///< method and model of the calibration
  std::optional<ImuModel> truth;  ///< the simulator's truth (written to DIR/truth.json)
  std::string store_dir;          ///< the store of calibrations by serial; "" = DIR/store
};

/// One position of the procedure and what was captured there.
struct FieldPosition {
  std::string label;
  Eigen::Matrix3d c_b_n = Eigen::Matrix3d::Identity();
  bool done = false;
  double start_s = 0, end_s = 0;   ///< capture window in the recording (s)
  Eigen::Vector3d gyro_mean = Eigen::Vector3d::Zero(), accel_mean = Eigen::Vector3d::Zero();  ///< (counts)
  std::size_t samples = 0;
  bool forced = false;             ///< started by the operator, not recognised
};

/// A live sample with its arrival (wall clock, ms since the epoch).
struct LiveSample {
  std::uint64_t seq = 0;
  double t = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero(), accel = Eigen::Vector3d::Zero();
  double arrival_ms = 0;
};

/// The dwell (s) that reaches the accuracy asked for with the noise specification `spec`.
double RequiredDwell(const FieldOptions& o, const ImuModel& spec);

/// A file name typed by a user, as a path inside `dir`: letters, digits, '-',
/// '_', '.' only, not starting with '.', at most 100 characters. Throws
/// UsageError otherwise: nothing typed reaches a path outside `dir`.
std::string SafePathIn(const std::string& dir, const std::string& name);

/// A guided calibration in a work folder. Thread-safe: the reader thread feeds
/// it, the server's handlers read snapshots and send commands.
class FieldSession {
 public:
  /// Opens DIR (created when missing) and resumes from DIR/field_state.json
  /// when it exists. Throws Error when the state belongs to another procedure.
  FieldSession(std::string workdir, FieldSetup setup);
  ~FieldSession();
  FieldSession(const FieldSession&) = delete;
  FieldSession& operator=(const FieldSession&) = delete;

  /// Feeds bytes as read from the source (lines may be split anywhere).
  void FeedText(std::string_view chunk, double arrival_ms);
  /// The source failed (device gone, read error): shown as an error; samples are kept.
  void SourceError(const std::string& message);
  /// Called periodically: notices a stream that stopped.
  void Tick(double wall_ms);
  /// Operator: start the capture of the current position now, attitude unrecognised.
  void ForceStart();
  /// Operator: restart the current position (drops its capture in progress).
  void RedoCurrent();
  /// The live simulator was placed at position k (remembered for a resume).
  void NoteSimPlaced(int k);
  /// The run the live simulator resumes with.
  int SimResumeRun() const;

  /// JSON snapshot for the page: state, positions, live indicators, errors.
  std::string StatusJson() const;
  /// Samples with seq > after (at most `max`), as JSON {"last":seq,"arrival_ms":..,"t":[..],"gx":[..],...}.
  std::string SamplesJson(std::uint64_t after, std::size_t max = 4000) const;
  /// Geometry of the positions done: dilution per parameter and the best next position.
  std::string GeometryJson() const;

  /// Calibrates the positions done (library workflow) on the samples so far, frozen
  /// in DIR/calibrated/ (session.json, imu.csv); writes DIR/session.json,
  /// DIR/calibration.json and DIR/report.html. Returns the result's JSON plus a summary.
  std::string CalibrateJson();
  /// Saves DIR/calibration.json into STORE/<serial>/<UTC date-time>.json (STORE: setup.store_dir or DIR/store) and
  /// lists earlier calibrations of that serial with their differences in sigma.
  std::string SaveToStore(const std::string& serial);

  const std::string& workdir() const { return dir_; }
  std::size_t samples() const;
  std::size_t bad_lines() const;
  int current() const;  ///< index of the position to capture next (= count when all done)

 private:
  void ProcessLine(std::string_view line, double arrival_ms);
  void Ingest(double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double arrival_ms);
  void UpdateDetector();
  void SaveState() const;
  void LoadState();
  void OpenFiles();
  std::string GeometryLocked() const;
  std::vector<PositionMean> DoneMeans() const;

  std::string dir_;
  FieldSetup s_;
  mutable std::mutex mu_;
  std::vector<FieldPosition> pos_;
  int current_ = 0;
  int sim_placed_ = -1;
  int rec_fd_ = -1, raw_fd_ = -1;
  std::string partial_;
  std::string header_;             // the stream's header line, when it has one
  bool header_decided_ = false;
  std::size_t lines_ok_ = 0, bad_ = 0, total_samples_ = 0;
  double last_t_ = -1e300, offset_ = 0;
  bool have_last_ = false;
  std::uint64_t seq_ = 0;
  std::deque<LiveSample> live_;    // last minute or so, for the plots
  std::deque<LiveSample> win_;     // the last settle_s, for the detector
  // Detector and capture.
  bool still_ = false, in_attitude_ = false;
  std::string recognised_;
  double up_error_deg_ = 180;
  Eigen::Vector3d noise_ratio_ = Eigen::Vector3d::Zero();  // accel sd / predicted
  Eigen::Vector3d gyro_noise_ratio_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d up_measured_ = Eigen::Vector3d::UnitZ();
  bool capturing_ = false, forced_ = false;
  double cap_start_ = 0, cap_last_ = 0;
  Eigen::Vector3d cap_g_ = Eigen::Vector3d::Zero(), cap_a_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d cap_ref_g_ = Eigen::Vector3d::Zero(), cap_ref_a_ = Eigen::Vector3d::Zero();
  std::size_t cap_n_ = 0;
  double dwell_s_ = 30;
  std::vector<std::string> errors_;   // shown on the page, newest last
  std::string notice_;                // the last event ("capture of DNE done")
  double last_arrival_ms_ = 0;
  bool stalled_ = false, source_failed_ = false;
  std::string last_result_;           // status of the last calibration
};

/// Reads the bytes of `fd` (a serial port or a pseudo-terminal) into `session`
/// on its own thread, and ticks it so that a stream that stops is noticed. A
/// device that disappears (hang-up, read error) is reported to the session
/// (SourceError) and ends the thread; the samples so far stay in the recording.
class LineReader {
 public:
  LineReader(int fd, FieldSession* session, std::string name);
  ~LineReader();  ///< stops; does not close fd
  LineReader(const LineReader&) = delete;
  LineReader& operator=(const LineReader&) = delete;
  void Stop();
  bool running() const { return running_; }

 private:
  void Loop();
  int fd_;
  FieldSession* session_;
  std::string name_;
  std::atomic<bool> stop_{false}, running_{true};
  std::thread thread_;
};

}  // namespace strapcal
