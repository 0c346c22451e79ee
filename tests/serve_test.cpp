// strapcal serve over HTTP (apps/cmd_serve.cpp): the token, the loopback binding, bounded bodies,
// names outside the work folder, and a device's errors shown on the page without losing samples.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "strapcal/field_session.hpp"
#include "test_util.hpp"
// After Eigen: <resolv.h>, which httplib includes, defines the macro _res, a parameter name in Eigen.
#include <httplib.h>

namespace strapcal {
namespace {
using nlohmann::json;

// A `strapcal serve` reading a pseudo-terminal as its --device; the test writes the lines.
class Server {
 public:
  explicit Server(const std::string& name, const std::string& extra = "") {
    pty_ = OpenPseudoTerminal();
    dir_ = test::TempDir(name);
    int out[2];
    EXPECT_EQ(::pipe(out), 0);
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(out[1], 1);
      ::close(out[0]);
      const std::string cmd = std::string(STRAPCAL_CLI) + " serve --device " + pty_.slave_name +
                              " --imu nav-fog --stream-timeout 0.5 --workdir " + dir_ + " " + extra;
      ::execl("/bin/sh", "sh", "-c", ("exec " + cmd).c_str(), static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(out[1]);
    std::string text;
    char buf[512];
    const std::regex re("open: http://127\\.0\\.0\\.1:(\\d+)/\\?token=([0-9a-f]+)");
    std::smatch m;
    while (!std::regex_search(text, m, re)) {
      const ssize_t n = ::read(out[0], buf, sizeof buf);
      if (n <= 0) break;
      text.append(buf, static_cast<std::size_t>(n));
    }
    ::close(out[0]);
    EXPECT_TRUE(std::regex_search(text, m, re)) << text;
    if (m.size() == 3) {
      port_ = std::stoi(m[1]);
      token_ = m[2];
    }
  }
  ~Server() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      ::waitpid(pid_, nullptr, 0);
    }
    if (pty_.master >= 0) ::close(pty_.master);
    ::close(pty_.slave);
  }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port_);
    c.set_read_timeout(10, 0);
    return c;
  }
  std::string Q(const std::string& path) const { return path + "?token=" + token_; }
  void Write(const std::string& s) { ASSERT_EQ(::write(pty_.master, s.data(), s.size()), static_cast<ssize_t>(s.size())); }
  void Unplug() {
    ::close(pty_.master);
    pty_.master = -1;
  }
  json Status() {
    auto r = Client().Get(Q("/api/status").c_str());
    if (!r || r->status != 200) return json();
    return json::parse(r->body);
  }
  int port_ = 0;
  std::string token_, dir_;

 private:
  PseudoTerminal pty_;
  pid_t pid_ = -1;
};

TEST(Serve, RefusesEveryRequestWithoutTheToken) {
  Server s("serve_token");
  ASSERT_GT(s.port_, 0);
  auto c = s.Client();
  for (const char* p : {"/", "/api/status", "/api/geometry", "/api/live", "/file/imu.csv"}) {
    auto none = c.Get(p);
    ASSERT_TRUE(none) << p;
    EXPECT_EQ(none->status, 403) << p;
    auto wrong = c.Get((std::string(p) + "?token=" + std::string(s.token_.size(), '0')).c_str());
    ASSERT_TRUE(wrong);
    EXPECT_EQ(wrong->status, 403) << p;
    auto shorter = c.Get((std::string(p) + "?token=" + s.token_.substr(1)).c_str());
    ASSERT_TRUE(shorter);
    EXPECT_EQ(shorter->status, 403) << p;
  }
  auto post = c.Post("/api/force", "{}", "application/json");
  ASSERT_TRUE(post);
  EXPECT_EQ(post->status, 403);
  auto ok = c.Get(s.Q("/").c_str());
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200);
  EXPECT_NE(ok->body.find("strapcal field calibration"), std::string::npos);
  EXPECT_EQ(ok->body.find("http://"), std::string::npos);  // nothing fetched from the network
  EXPECT_EQ(ok->body.find("https://"), ok->body.find("https://github.com/leeoniya/uPlot"));  // uPlot's licence comment only
  // A page of another site that reaches the port under another name (DNS rebinding) is refused too.
  auto rebinding = c.Get(s.Q("/api/status").c_str(), {{"Host", "evil.example:" + std::to_string(s.port_)}});
  ASSERT_TRUE(rebinding);
  EXPECT_EQ(rebinding->status, 403);
}

TEST(Serve, ListensOnTheLoopbackAddressOnly) {
  Server s("serve_bind");
  ASSERT_GT(s.port_, 0);
  // /proc/net/tcp: local address as hex IP:port; state 0A = LISTEN.
  std::ifstream in("/proc/net/tcp");
  std::string line;
  const std::string port = fmt::format("{:04X}", s.port_);
  int listening = 0;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string sl, local, remote, st;
    ls >> sl >> local >> remote >> st;
    if (st != "0A" || local.size() < 5 || local.substr(local.size() - 4) != port) continue;
    ++listening;
    EXPECT_EQ(local, "0100007F:" + port) << "listening on " << local;
  }
  EXPECT_EQ(listening, 1);
  std::ifstream in6("/proc/net/tcp6");
  while (std::getline(in6, line)) {
    std::istringstream ls(line);
    std::string sl, local, remote, st;
    ls >> sl >> local >> remote >> st;
    EXPECT_FALSE(st == "0A" && local.size() > 4 && local.substr(local.size() - 4) == port) << "tcp6 " << local;
  }
}

TEST(Serve, RefusesNamesOutsideTheWorkFolderAndOversizedBodies) {
  Server s("serve_paths", "--max-body 4096");
  ASSERT_GT(s.port_, 0);
  auto c = s.Client();
  std::ofstream(s.dir_ + "/../serve_paths_secret.txt") << "CONTENT-0xC0FFEE";
  for (const char* p : {"/file/..%2Fserve_paths_secret.txt", "/file/%2E%2E%2Fserve_paths_secret.txt",
                        "/file/.%2E/serve_paths_secret.txt", "/file/%2Fetc%2Fpasswd", "/file/.hidden"}) {
    auto r = c.Get(s.Q(p).c_str());
    ASSERT_TRUE(r) << p;
    EXPECT_TRUE(r->status == 403 || r->status == 404 || r->status == 400) << p << " " << r->status;
    EXPECT_EQ(r->body.find("CONTENT-0xC0FFEE"), std::string::npos) << p;
  }
  auto inside = c.Get(s.Q("/file/field_state.json").c_str());
  ASSERT_TRUE(inside);
  EXPECT_EQ(inside->status, 200);
  auto serial = c.Post(s.Q("/api/save").c_str(), R"({"serial":"../../outside"})", "application/json");
  ASSERT_TRUE(serial);
  EXPECT_EQ(serial->status, 400);
  EXPECT_NE(serial->body.find("refused name"), std::string::npos) << serial->body;
  EXPECT_FALSE(std::filesystem::exists(s.dir_ + "/../../outside"));
  auto big = c.Post(s.Q("/api/save").c_str(), std::string(100000, 'x'), "application/json");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
}

TEST(Serve, ShowsGarbageAStoppedStreamAndADisappearingDeviceAsErrorsAndKeepsTheSamples) {
  Server s("serve_errors");
  ASSERT_GT(s.port_, 0);
  std::string good = "t,gx,gy,gz,ax,ay,az\n";
  for (int i = 0; i < 100; ++i) good += fmt::format("{:.3f},1,2,3,4,5,18600\n", i * 0.005);
  s.Write(good);
  s.Write("0.600,1,2,three,4,5,6\n");
  // Then nothing for longer than --stream-timeout 0.5 s.
  json st;
  for (int i = 0; i < 200 && !(st.is_object() && st["stalled"].get<bool>()); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    st = s.Status();
  }
  ASSERT_TRUE(st.is_object());
  EXPECT_EQ(st["samples"], 100);
  EXPECT_EQ(st["bad_lines"], 1);
  ASSERT_GE(st["errors"].size(), 2u) << st.dump();
  EXPECT_NE(st["errors"][0].get<std::string>().find("stream line 101"), std::string::npos) << st["errors"][0];
  EXPECT_NE(st["errors"][1].get<std::string>().find("the stream stopped"), std::string::npos) << st["errors"][1];
  s.Unplug();
  for (int i = 0; i < 200 && !(st.is_object() && st["source_failed"].get<bool>()); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    st = s.Status();  // the server is still there
  }
  ASSERT_TRUE(st.is_object());
  EXPECT_NE(st["errors"].back().get<std::string>().find("disappeared"), std::string::npos) << st.dump();
  auto rec = s.Client().Get(s.Q("/file/imu.csv").c_str());
  ASSERT_TRUE(rec);
  EXPECT_EQ(std::count(rec->body.begin(), rec->body.end(), '\n'), 101);
}

}  // namespace
}  // namespace strapcal
