// strapcal serve: the guided field calibration as a local web page (field_session.hpp, field_page.hpp).
// The server (cpp-httplib) binds 127.0.0.1 only and requires a random token on every request;
// bodies are bounded; nothing typed reaches a shell, and file names are checked by SafePathIn.
// Live data go by server-sent events: a one-way stream over plain HTTP, so the token check and
// the loopback binding apply as to every other request, EventSource reconnects by itself, and
// cpp-httplib 0.11 (Debian's) has no WebSocket server.

#include <atomic>
#include <csignal>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fmt/format.h>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "commands.hpp"
#include "recording_options.hpp"
#include "strapcal/calibrate.hpp"
#include "strapcal/error.hpp"
#include "strapcal/field_page.hpp"
#include "strapcal/field_session.hpp"
#include "strapcal/imu_presets.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/atomic_file.hpp"
// After Eigen: <resolv.h>, which httplib includes, defines the macro _res, a parameter name in Eigen.
#include <httplib.h>

namespace strapcal::cli {
namespace {

struct Args {
  std::string device, simulate, workdir, store, procedure = "best6", imu, prior, method = "norm-lm", model;
  std::vector<std::string> replay;
  int baud = 115200, port = 0;
  double speed = 1, latitude = 43.88, height = 220, sim_rate = 200, placement = 0.5;
  std::optional<double> gravity;
  std::uint64_t seed = 1;
  FieldOptions field;
  std::size_t max_body = 65536;
  ReaderArgs reader;
};

std::string RandomToken() {
  std::random_device rd;  // /dev/urandom
  std::string t;
  for (int i = 0; i < 4; ++i) t += fmt::format("{:08x}", rd());
  return t;
}

bool SameToken(const std::string& a, const std::string& b) {  // constant time in the length of b
  unsigned diff = a.size() != b.size();
  for (std::size_t i = 0; i < b.size(); ++i) diff |= static_cast<unsigned>(i < a.size() ? a[i] : 0) ^ b[i];
  return diff == 0;
}

void JsonError(httplib::Response& res, int status, const std::string& message) {
  res.status = status;
  res.set_content(nlohmann::json{{"error", message}}.dump(), "application/json");
}

const char* ContentType(const std::string& name) {
  auto ends = [&](const char* e) { return name.size() >= std::strlen(e) && name.compare(name.size() - std::strlen(e), std::string::npos, e) == 0; };
  if (ends(".html")) return "text/html; charset=utf-8";
  if (ends(".json")) return "application/json";
  return "text/plain; charset=utf-8";
}

int Run(const Args& a) {
  std::signal(SIGPIPE, SIG_IGN);  // a page that went away is an error of its write, not the end of the server
  const int sources = !a.device.empty() + !a.replay.empty() + !a.simulate.empty();
  if (sources != 1) throw UsageError("give one source: --device PATH, --replay FILE or --simulate IMU");
  if (a.port < 0 || a.port > 65535) throw UsageError(fmt::format("invalid option: port = {}; expected 0 to 65535", a.port));
  if (a.max_body < 1024) throw UsageError(fmt::format("invalid option: max-body = {} (bytes); expected >= 1024", a.max_body));
  FieldSetup setup;
  setup.site = Site::At(a.latitude, a.height, a.gravity);
  setup.procedure = ResolveProcedure(a.procedure, a.latitude);
  setup.options = a.field;
  setup.store_dir = a.store;
  setup.calibrate.method = ParseMethod(a.method);
  setup.calibrate.model = a.model;
  setup.calibrate.trim_s = 0;  // a capture starts only once the unit is still
  if (const std::string e = setup.calibrate.Validate(); !e.empty()) throw UsageError(e);
  std::optional<ImuPreset> sim;
  if (!a.simulate.empty()) {
    sim = MakeImuPreset(a.simulate, a.seed);
    setup.prior = sim->nominal;
    setup.truth = sim->truth;
    setup.simulated = true;
    setup.rate_hz = a.sim_rate;
    setup.reader = ImuCsvReaderOptions();
    if (a.reader.Given()) throw UsageError("--simulate writes strapcal imu.csv lines: reader flags do not apply");
  } else {
    if (a.imu.empty() && a.prior.empty())
      throw UsageError("give the IMU's nominal values and noise figures: --imu PRESET or --prior FILE");
    setup.prior = a.imu.empty() ? ImuModel{} : MakeImuPreset(a.imu, 1).nominal;
    if (!a.prior.empty()) {
      const Prior p = LoadPrior(a.prior);
      if (p.gyro) setup.prior.gyro = *p.gyro;
      if (p.accel) setup.prior.accel = *p.accel;
      if (setup.prior.name.empty()) setup.prior.name = a.prior;
    }
    setup.reader = a.reader.Resolve(ReaderOptions{});
    setup.rate_hz = setup.reader.rate_hz > 0 ? setup.reader.rate_hz : a.sim_rate;
    if (!a.replay.empty()) setup.reader = ReplayReaderOptions(setup.reader);
  }
  // The source: always a terminal device read by the same reader thread.
  std::optional<PseudoTerminal> pty;
  std::string device = a.device;
  if (device.empty()) {
    pty = OpenPseudoTerminal();
    device = pty->slave_name;
  }
  setup.source_name = a.simulate.empty() ? (a.replay.empty() ? device : fmt::format("replay of {} via {}", a.replay[0], device))
                                         : fmt::format("simulator {} (seed {}) via {}", a.simulate, a.seed, device);
  FieldSession session(a.workdir, setup);
  const int fd = OpenSerialPort(device, a.baud);
  std::unique_ptr<LiveSimulator> live;
  std::unique_ptr<Replayer> replayer;
  if (sim) {
    LiveSimulatorOptions so;
    so.seed = a.seed;
    so.rate_hz = a.sim_rate;
    so.speed = a.speed;
    so.placement_error_deg = a.placement;
    so.truth_path = (std::filesystem::path(a.workdir) / "truth.json").string();
    so.truth_procedure = setup.procedure.name;
    live = std::make_unique<LiveSimulator>(*sim, StaticAttitudes(setup.procedure), setup.site, so, pty->master,
                                           session.SimResumeRun());
  } else if (!a.replay.empty()) {
    ReaderOptions ro = a.reader.Resolve(ReaderOptions{});
    replayer = std::make_unique<Replayer>(a.replay, ro, a.speed, pty->master);
  }
  LineReader reader(fd, &session, device);

  httplib::Server svr;
  const std::string token = RandomToken();
  int port = a.port;
  if (port == 0) port = svr.bind_to_any_port("127.0.0.1");
  else if (!svr.bind_to_port("127.0.0.1", port)) port = -1;
  if (port <= 0) throw Error(fmt::format("cannot listen on 127.0.0.1:{} (in use?); give another --port", a.port));
  const std::string host1 = fmt::format("127.0.0.1:{}", port), host2 = fmt::format("localhost:{}", port);
  svr.set_payload_max_length(a.max_body);
  svr.set_pre_routing_handler([&](const httplib::Request& req, httplib::Response& res) {
    const std::string host = req.get_header_value("Host");
    if (host != host1 && host != host2) {  // DNS rebinding: a page of another origin under a local name
      JsonError(res, 403, "forbidden: unexpected Host header");
      return httplib::Server::HandlerResponse::Handled;
    }
    std::string given = req.get_param_value("token");
    if (given.empty()) given = req.get_header_value("X-Strapcal-Token");
    if (!SameToken(given, token)) {
      JsonError(res, 403, "forbidden: the token of the address that strapcal serve printed is required");
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  auto guarded = [](auto fn) {
    return [fn](const httplib::Request& req, httplib::Response& res) {
      try {
        fn(req, res);
      } catch (const UsageError& e) {
        JsonError(res, 400, e.what());
      } catch (const std::exception& e) {
        JsonError(res, 422, e.what());
      }
    };
  };
  const std::string page = FieldPageHtml();
  svr.Get("/", [&](const httplib::Request&, httplib::Response& res) { res.set_content(page, "text/html; charset=utf-8"); });
  svr.Get("/api/status", guarded([&](const httplib::Request&, httplib::Response& res) {
            res.set_content(session.StatusJson(), "application/json");
          }));
  svr.Get("/api/geometry", guarded([&](const httplib::Request&, httplib::Response& res) {
            res.set_content(session.GeometryJson(), "application/json");
          }));
  std::atomic<bool> stopping{false};
  svr.Get("/api/live", [&](const httplib::Request& req, httplib::Response& res) {
    auto after = std::make_shared<std::uint64_t>(0);
    if (req.has_param("after")) *after = std::strtoull(req.get_param_value("after").c_str(), nullptr, 10);
    auto tick = std::make_shared<int>(0);
    res.set_header("Cache-Control", "no-cache");
    res.set_chunked_content_provider("text/event-stream", [&, after, tick](std::size_t, httplib::DataSink& sink) {
      std::string out;
      if ((*tick)++ % 4 == 0) out += "event: status\ndata: " + session.StatusJson() + "\n\n";
      const std::string s = session.SamplesJson(*after);
      const auto k = s.find(',');
      const std::uint64_t last = std::strtoull(s.c_str() + 8, nullptr, 10);  // {"last":N,...
      if (last > *after && k != std::string::npos) {
        out += "event: samples\ndata: " + s + "\n\n";
        *after = last;
      }
      if (!out.empty() && !sink.write(out.data(), out.size())) return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      return !stopping.load();
    });
  });
  svr.Post("/api/sim/place", guarded([&](const httplib::Request&, httplib::Response& res) {
             if (!live) throw UsageError("no simulated unit: the source is a device or a replay");
             const int k = session.current();
             live->Place(k);
             session.NoteSimPlaced(k);
             res.set_content(nlohmann::json{{"placed", k}}.dump(), "application/json");
           }));
  svr.Post("/api/sim/pause", guarded([&](const httplib::Request& req, httplib::Response& res) {
             if (!live) throw UsageError("no simulated unit: the source is a device or a replay");
             const auto j = nlohmann::json::parse(req.body);
             live->Pause(j.at("paused").get<bool>());
             res.set_content("{}", "application/json");
           }));
  svr.Post("/api/force", guarded([&](const httplib::Request&, httplib::Response& res) {
             session.ForceStart();
             res.set_content("{}", "application/json");
           }));
  svr.Post("/api/calibrate", guarded([&](const httplib::Request&, httplib::Response& res) {
             res.set_content(session.CalibrateJson(), "application/json");
           }));
  svr.Post("/api/save", guarded([&](const httplib::Request& req, httplib::Response& res) {
             nlohmann::json j;
             try {
               j = nlohmann::json::parse(req.body);
             } catch (const std::exception&) {
               throw UsageError("expected a JSON body {\"serial\": \"...\"}");
             }
             if (!j.contains("serial") || !j["serial"].is_string()) throw UsageError("expected {\"serial\": \"...\"}");
             res.set_content(session.SaveToStore(j["serial"].get<std::string>()), "application/json");
           }));
  svr.Get(R"(/file/(.*))", [&](const httplib::Request& req, httplib::Response& res) {
    std::string path;
    try {
      path = SafePathIn(a.workdir, req.matches[1].str());
    } catch (const UsageError& e) {
      JsonError(res, 403, e.what());
      return;
    }
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      JsonError(res, 404, "no such file in the work folder: " + req.matches[1].str());
      return;
    }
    res.set_content(ReadFile(path), ContentType(path));
  });
  std::printf("strapcal serve: %s; work folder %s\nopen: http://127.0.0.1:%d/?token=%s\n", setup.source_name.c_str(),
              a.workdir.c_str(), port, token.c_str());
  std::fflush(stdout);
  svr.listen_after_bind();
  stopping = true;
  return 0;
}

}  // namespace

void AddServe(CLI::App& app) {
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "serve", "Guided field calibration: a local web page that walks the operator through the positions with a live IMU");
  cmd->add_option("--device", a->device, "Serial device of the IMU (lines in any format the reader knows)");
  cmd->add_option("--baud", a->baud, "Baud rate of --device")->capture_default_str();
  cmd->add_option("--replay", a->replay, "Replay a recording as a live IMU (one file, or the imu_tk pair)");
  cmd->add_option("--speed", a->speed, "Replay or simulation speed (x real time)")->capture_default_str();
  cmd->add_option("--simulate", a->simulate, "Simulate a live IMU: paper-fog, nav-fog, tactical-fog, mems");
  cmd->add_option("--seed", a->seed, "Seed of --simulate")->capture_default_str();
  cmd->add_option("--sim-rate", a->sim_rate, "Output rate of --simulate (Hz); nominal rate of other sources")->capture_default_str();
  cmd->add_option("--placement-error-deg", a->placement, "1-sigma placement error of the simulated hand (deg)")->capture_default_str();
  cmd->add_option("--imu", a->imu, "Nominal values and noise figures of the IMU of --device/--replay (a preset)");
  cmd->add_option("--prior", a->prior, "Factory values (JSON, as for calibrate --prior)");
  cmd->add_option("--procedure,-p", a->procedure, "best6, paper-table3, tilted12, classic6, ... or a JSON file")->capture_default_str();
  cmd->add_option("--latitude", a->latitude, "Geodetic latitude (deg)")->capture_default_str();
  cmd->add_option("--height", a->height, "Height above the ellipsoid (m)")->capture_default_str();
  cmd->add_option("--gravity", a->gravity, "Local gravity (m/s^2), instead of WGS-84 normal gravity");
  cmd->add_option("--method", a->method, "Calibration method (as for calibrate)")->capture_default_str();
  cmd->add_option("--model", a->model, "Model of the method (as for calibrate)");
  cmd->add_option("--dwell", a->field.min_dwell_s, "Shortest capture per position (s)")->capture_default_str();
  cmd->add_option("--accel-target-ug", a->field.accel_target_ug, "1-sigma of each accelerometer mean asked for (ug)");
  cmd->add_option("--gyro-target-dph", a->field.gyro_target_dph, "1-sigma of each gyro mean asked for (deg/h)");
  cmd->add_option("--settle", a->field.settle_s, "Still this long before a capture starts (s)")->capture_default_str();
  cmd->add_option("--still-factor", a->field.still_factor, "Still below this times the predicted noise (1)")->capture_default_str();
  cmd->add_option("--stream-timeout", a->field.stream_timeout_s, "No data this long is an error (s)")->capture_default_str();
  cmd->add_option("--port", a->port, "TCP port on 127.0.0.1 (0: any free port)")->capture_default_str();
  cmd->add_option("--max-body", a->max_body, "Largest request body accepted (bytes)")->capture_default_str();
  cmd->add_option("--workdir,-w", a->workdir, "Work folder: recording, state, results, store (resumed when it holds a session)")
      ->required();
  cmd->add_option("--store", a->store, "Store of calibrations by IMU serial number (default: WORKDIR/store)");
  AddReaderOptions(cmd, &a->reader);
  cmd->callback([a] {
    const int rc = Run(*a);
    if (rc != 0) throw Error("serve failed");
  });
}

}  // namespace strapcal::cli
