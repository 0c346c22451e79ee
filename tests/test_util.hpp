#pragma once
// Helpers shared by the tests: temporary directories, running the CLI, the
// one Gaussian generator, and a plain overlapping Allan deviation by direct summation.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstdint>
#include <numbers>
#include <random>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <sys/wait.h>
#include <unistd.h>

#include "strapcal/rng.hpp"

namespace strapcal::test {

/// A fresh, empty temporary directory <TMPDIR>/strapcal_test_<name> (any
/// earlier one is removed first: a test never sees an older binary's files).
inline std::string TempDir(const std::string& name) {
  const auto p = std::filesystem::temp_directory_path() / ("strapcal_test_" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}


/// The two-sided nσ bound for `checks` independent checks of one test, so
/// that the whole test fails with probability `family_alpha` when the code
/// is right (Bonferroni): P(|z| > nσ) = family_alpha / checks.
inline double SigmaBound(int checks, double family_alpha = 1e-3) {
  const double p = family_alpha / std::max(checks, 1);
  double lo = 0, hi = 40;  // erfc(z/√2) = p, by bisection
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (std::erfc(mid / std::sqrt(2.0)) > p ? lo : hi) = mid;
  }
  return hi;
}

/// Monte Carlo trial count: STRAPCAL_MC_TRIALS when set (make test-long sets
/// it, >= 300), else `short_default` (make test).
inline int McTrials(int short_default) {
  if (const char* e = std::getenv("STRAPCAL_MC_TRIALS"); e && std::atoi(e) > 0) return std::atoi(e);
  return short_default;
}

/// Relative 1σ of a standard-deviation estimate from n Gaussian samples,
/// ≈ 1/√(2(n−1)): the spread of an MC scatter/reported-σ ratio.
inline double RatioSigma(int n) { return 1.0 / std::sqrt(2.0 * (n - 1)); }

/// A simulated session made for this test process only (fresh, never reused
/// from an earlier run or another binary): `strapcal simulate <args> --out DIR`.
/// Returns DIR, or "" after an ADD_FAILURE with the CLI's message.
struct CliResult {
  int exit_code = -1;
  std::string out, err;
};

/// Runs `strapcal <args>` and captures stdout, stderr and the exit code.
inline CliResult RunCli(const std::string& args) {
  // Unique capture files: ctest runs tests in parallel processes.
  static int counter = 0;
  const std::string dir = std::filesystem::temp_directory_path().string();
  const std::string tag = std::to_string(::getpid()) + "_" + std::to_string(counter++);
  const std::string o = dir + "/strapcal_cli_" + tag + ".out", e = dir + "/strapcal_cli_" + tag + ".err";
  const std::string cmd = std::string(STRAPCAL_CLI) + " " + args + " >" + o + " 2>" + e;
  const int rc = std::system(cmd.c_str());
  CliResult r;
  r.exit_code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  auto slurp = [](const std::string& f) {
    std::ifstream in(f);
    std::stringstream ss;
    ss << in.rdbuf();
    return ss.str();
  };
  r.out = slurp(o);
  r.err = slurp(e);
  std::filesystem::remove(o);
  std::filesystem::remove(e);
  return r;
}

/// Standard normal deviates by Box-Muller from a seeded std::mt19937_64: the
/// same stream on every standard library (std:: distributions differ), the one
/// Gaussian generator of the tests.
class Normal {
 public:
  explicit Normal(std::uint64_t seed) : rng_(seed) {}
  double operator()() {
    if (have_) {
      have_ = false;
      return spare_;
    }
    double u1 = 0.0;
    do u1 = Uniform(); while (u1 <= 0.0);
    const double u2 = Uniform();
    const double r = std::sqrt(-2.0 * std::log(u1)), a = 2.0 * std::numbers::pi * u2;
    spare_ = r * std::sin(a);
    have_ = true;
    return r * std::cos(a);
  }
  /// Three deviates.
  Eigen::Vector3d Vec() {
    const double a = (*this)(), b = (*this)(), c = (*this)();
    return {a, b, c};
  }
  /// Uniform in [0, 1) with 53 random bits.
  double Uniform() { return static_cast<double>(rng_() >> 11) * 0x1.0p-53; }

 private:
  std::mt19937_64 rng_;
  bool have_ = false;
  double spare_ = 0.0;
};

/// A simulated session made by this test process (`strapcal simulate <args>
/// --out DIR`), shared by the tests of one process and removed when it exits:
/// never a session cached by an earlier run, which could make a test pass
/// against an older binary. DIR is <TMPDIR>/strapcal_<name>_<pid>.
inline std::string FreshSession(const std::string& name, const std::string& args) {
  struct Made {
    std::vector<std::string> dirs;
    ~Made() {
      std::error_code ec;
      for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
    }
  };
  static Made made;
  const std::string dir =
      (std::filesystem::temp_directory_path() / ("strapcal_" + name + "_" + std::to_string(::getpid()))).string();
  if (std::find(made.dirs.begin(), made.dirs.end(), dir) != made.dirs.end()) return dir;
  std::filesystem::remove_all(dir);
  made.dirs.push_back(dir);
  const auto r = RunCli("simulate " + args + " --out " + dir);
  if (r.exit_code != 0) return "simulate failed: " + r.err;
  return dir;
}

/// Overlapping Allan deviation at cluster size m of a rate series x with
/// sample time dt, by direct summation over the integrated signal.
inline double AdevDirect(const std::vector<double>& x, std::size_t m, double dt) {
  std::vector<long double> theta(x.size() + 1, 0.0L);
  for (std::size_t k = 0; k < x.size(); ++k) theta[k + 1] = theta[k] + static_cast<long double>(x[k]) * dt;
  const std::size_t n = theta.size();
  long double acc = 0;
  for (std::size_t k = 0; k + 2 * m < n; ++k) {
    const long double d = theta[k + 2 * m] - 2 * theta[k + m] + theta[k];
    acc += d * d;
  }
  const double tau = m * dt;
  return std::sqrt(static_cast<double>(acc / (2.0L * tau * tau * (n - 2 * m))));
}

// Three Gaussian draws as a vector, z drawn first. Named draws because the
// order of a constructor's arguments is unspecified (g++ goes right to left,
// clang left to right): written inline, the two compilers' tests see different
// data. z first keeps the data the g++ builds have always drawn.
inline Eigen::Vector3d GaussianVector(Rng& rng) {
  const double z = rng.Gaussian(), y = rng.Gaussian(), x = rng.Gaussian();
  return {x, y, z};
}

// A uniformly random rotation (a normalised Gaussian quaternion), drawn in the
// same fixed order (z, y, x, w) for the same reason.
inline Eigen::Matrix3d RandomRotation(Rng& rng) {
  const double z = rng.Gaussian(), y = rng.Gaussian(), x = rng.Gaussian(), w = rng.Gaussian();
  return Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
}

}  // namespace strapcal::test
