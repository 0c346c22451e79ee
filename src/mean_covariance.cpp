#include "strapcal/mean_covariance.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "strapcal/error.hpp"
#include "strapcal/simulator.hpp"

namespace strapcal {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
const char kAxis[3] = {'x', 'y', 'z'};

// e^{-z} - 1 + z without cancellation (z >= 0).
double ExpTail(double z) {
  if (z < 1e-4) return z * z * (0.5 - z / 6.0 + z * z / 24.0);
  return std::expm1(-z) + z;
}

// (1/(|a||b|)) ∬ e^{-|t-s|/tau} ds dt over a x b: the mean correlation of a
// unit Gauss-Markov process over two windows, docs/theory.md (51).
double GmWindowCorrelation(double tau, const AveragingWindow& a, const AveragingWindow& b) {
  const double la = a.length_s(), lb = b.length_s();
  if (a.end_s <= b.start_s || b.end_s <= a.start_s) {  // disjoint: the product form, no cancellation
    const double gap = a.end_s <= b.start_s ? b.start_s - a.end_s : a.start_s - b.end_s;
    return tau * tau * std::exp(-gap / tau) * (-std::expm1(-la / tau)) * (-std::expm1(-lb / tau)) / (la * lb);
  }
  // Overlapping: I = G(a1 - b0) + G(a0 - b1) - G(a0 - b0) - G(a1 - b1), G(x) = tau² g(|x|/tau).
  auto G = [tau](double x) { return tau * tau * ExpTail(std::abs(x) / tau); };
  return (G(a.end_s - b.start_s) + G(a.start_s - b.end_s) - G(a.start_s - b.start_s) - G(a.end_s - b.end_s)) /
         (la * lb);
}

// ∫_0^x ∫_0^y min(t, s) ds dt (s³), x, y >= 0.
double MinIntegral(double x, double y) {
  if (x > y) std::swap(x, y);
  return x * x * y / 2.0 - x * x * x / 6.0;
}

double SlowCovariance(const ChannelNoiseFigures& n, const AveragingWindow& a, const AveragingWindow& b,
                      double origin_s) {
  double c = 0;
  if (n.bias_instability > 0)
    for (const GaussMarkovComponent& g : BiasInstabilityComponents(n.bias_instability))
      c += g.sigma * g.sigma * GmWindowCorrelation(g.tau_s, a, b);
  if (n.random_walk > 0) {
    const double a0 = std::max(0.0, a.start_s - origin_s), a1 = std::max(0.0, a.end_s - origin_s);
    const double b0 = std::max(0.0, b.start_s - origin_s), b1 = std::max(0.0, b.end_s - origin_s);
    c += n.random_walk * n.random_walk *
         (MinIntegral(a1, b1) - MinIntegral(a0, b1) - MinIntegral(a1, b0) + MinIntegral(a0, b0)) /
         (a.length_s() * b.length_s());
  }
  return c;
}

double WhiteCovariance(const ChannelNoiseFigures& n, const AveragingWindow& a, const AveragingWindow& b) {
  const double overlap = std::max(0.0, std::min(a.end_s, b.end_s) - std::max(a.start_s, b.start_s));
  return n.white_noise_density * n.white_noise_density * overlap / (a.length_s() * b.length_s());
}

std::string Describe(Sensor s, const TriadModel& spec) {
  const bool g = s == Sensor::kGyro;
  return fmt::format("white {:.3g}/{:.3g}/{:.3g} {}/sqrt(Hz), bias instability {:.3g}/{:.3g}/{:.3g} {}, random walk "
                     "{:.3g}/{:.3g}/{:.3g} {}/sqrt(s) (the prior's noise figures); positions correlated in time "
                     "(docs/theory.md §15)",
                     spec.white_noise_density(0), spec.white_noise_density(1), spec.white_noise_density(2),
                     g ? "rad/s" : "m/s^2", spec.bias_instability(0), spec.bias_instability(1),
                     spec.bias_instability(2), g ? "rad/s" : "m/s^2", spec.random_walk(0), spec.random_walk(1),
                     spec.random_walk(2), g ? "rad/s" : "m/s^2");
}

}  // namespace

const char* ToString(PositionNoise n) { return n == PositionNoise::kIndependent ? "independent" : "correlated"; }

PositionNoise ParsePositionNoise(const std::string& s) {
  if (s == "correlated") return PositionNoise::kCorrelated;
  if (s == "independent") return PositionNoise::kIndependent;
  throw UsageError(fmt::format("unknown position noise \"{}\"; expected correlated or independent", s));
}

ChannelNoiseFigures NoiseInCounts(const TriadModel& spec, int i) {
  const double k = std::abs(spec.scale_factor(i));
  return {spec.white_noise_density(i) * k, spec.bias_instability(i) * k, spec.random_walk(i) * k};
}

std::vector<AveragingWindow> WindowsOf(const std::vector<PositionMean>& positions) {
  std::vector<AveragingWindow> out;
  for (std::size_t k = 0; k < positions.size(); ++k) {
    const PositionMean& p = positions[k];
    AveragingWindow w{p.start_s, p.end_s};
    if (p.n_samples >= 2 && p.end_s > p.start_s) {
      const double half = 0.5 * (p.end_s - p.start_s) / static_cast<double>(p.n_samples - 1);
      w = {p.start_s - half, p.end_s + half};
    }
    if (!(w.length_s() > 0) || !std::isfinite(w.start_s) || !std::isfinite(w.end_s))
      throw Error(fmt::format("position {} \"{}\": averaging window {} s to {} s is empty; the covariance of the "
                              "means needs each window's times",
                              k + 1, p.label, p.start_s, p.end_s));
    out.push_back(w);
  }
  return out;
}

double WindowMeanCovariance(const ChannelNoiseFigures& n, const AveragingWindow& a, const AveragingWindow& b,
                            double origin_s) {
  return WhiteCovariance(n, a, b) + SlowCovariance(n, a, b, origin_s);
}

Eigen::MatrixXd SessionMeanCovariance(const ChannelNoiseFigures& n, const std::vector<AveragingWindow>& windows) {
  const int P = static_cast<int>(windows.size());
  double origin = kInf, total = 0;
  for (const AveragingWindow& w : windows) {
    origin = std::min(origin, w.start_s);
    total += w.length_s();
  }
  Eigen::MatrixXd white(P, P), slow(P, P);
  for (int p = 0; p < P; ++p)
    for (int q = p; q < P; ++q) {
      white(p, q) = white(q, p) = WhiteCovariance(n, windows[p], windows[q]);
      slow(p, q) = slow(q, p) = SlowCovariance(n, windows[p], windows[q], origin);
    }
  Eigen::VectorXd w(P);
  for (int p = 0; p < P; ++p) w(p) = windows[p].length_s() / total;
  const Eigen::VectorXd a = slow * w;
  const double c = w.dot(a);
  const Eigen::VectorXd one = Eigen::VectorXd::Ones(P);
  Eigen::MatrixXd C = white + slow - a * one.transpose() - one * a.transpose() + c * one * one.transpose();
  return 0.5 * (C + C.transpose());
}

MeanCovariance MeanCovarianceFromSpec(const std::vector<PositionMean>& positions, const ImuModel& spec) {
  MeanCovariance mc;
  if (positions.empty()) return mc;
  const std::vector<AveragingWindow> win = WindowsOf(positions);
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const TriadModel& t = s == Sensor::kGyro ? spec.gyro : spec.accel;
    bool any = false, all_white = true;
    for (int i = 0; i < 3; ++i) {
      const ChannelNoiseFigures f = NoiseInCounts(t, i);
      any = any || !f.Empty();
      all_white = all_white && f.white_noise_density > 0;
    }
    if (!any || !all_white) continue;  // without white noise on every axis the matrix may be singular
    for (int i = 0; i < 3; ++i) mc.Of(s)[i] = SessionMeanCovariance(NoiseInCounts(t, i), win);
    (s == Sensor::kGyro ? mc.gyro_model : mc.accel_model) = Describe(s, t);
  }
  return mc;
}

void CheckMeanCovariance(const std::string& method, Sensor sensor, const std::array<Eigen::MatrixXd, 3>& cov,
                         std::size_t P) {
  for (int i = 0; i < 3; ++i) {
    const Eigen::MatrixXd& C = cov[i];
    if (C.rows() != static_cast<Eigen::Index>(P) || C.cols() != static_cast<Eigen::Index>(P))
      throw Error(fmt::format("{}: the covariance of the {} {} means is {} x {}; expected {} x {} (one row per "
                              "position, in the order of the means)",
                              method, ToString(sensor), kAxis[i], C.rows(), C.cols(), P, P));
    if (!C.allFinite())
      throw Error(fmt::format("{}: the covariance of the {} {} means is not finite", method, ToString(sensor), kAxis[i]));
    const double scale = std::max(C.diagonal().cwiseAbs().maxCoeff(), 1e-300);
    if ((C - C.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale || !(C.diagonal().minCoeff() > 0))
      throw Error(fmt::format("{}: the covariance of the {} {} means is not symmetric with a positive diagonal",
                              method, ToString(sensor), kAxis[i]));
  }
}

Eigen::Vector3d DwellLimit(const TriadModel& spec, double gap) {
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) {
    const ChannelNoiseFigures n{spec.white_noise_density(i), spec.bias_instability(i), spec.random_walk(i)};
    // Slow minus white share of the variance of m1 - m2 at dwell T: increasing in T.
    auto excess = [&](double T) {
      const AveragingWindow a{0, T}, b{T + gap, 2 * T + gap};
      const double white = 2 * n.white_noise_density * n.white_noise_density / T;
      const double slow = SlowCovariance(n, a, a, 0) + SlowCovariance(n, b, b, 0) - 2 * SlowCovariance(n, a, b, 0);
      return slow - white;
    };
    if (!(n.white_noise_density > 0)) {
      out(i) = 0;
      continue;
    }
    double lo = 0.01, hi = 1e7;
    if (excess(hi) < 0) {
      out(i) = kInf;
      continue;
    }
    if (excess(lo) > 0) {
      out(i) = lo;
      continue;
    }
    for (int it = 0; it < 80; ++it) {
      const double mid = std::sqrt(lo * hi);
      (excess(mid) > 0 ? hi : lo) = mid;
    }
    out(i) = std::sqrt(lo * hi);
  }
  return out;
}

}  // namespace strapcal
