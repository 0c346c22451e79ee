#include "strapcal/mean_covariance.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <span>

#include "parallel.hpp"
#include "strapcal/allan.hpp"
#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/simulator.hpp"

namespace strapcal {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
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

const char* ToString(PositionNoise n) {
  switch (n) {
    case PositionNoise::kIndependent: return "independent";
    case PositionNoise::kPrior: return "prior";
    case PositionNoise::kRests: return "rests";
    case PositionNoise::kCorrelated: break;
  }
  return "correlated";
}

PositionNoise ParsePositionNoise(const std::string& s) {
  for (PositionNoise n : {PositionNoise::kCorrelated, PositionNoise::kIndependent, PositionNoise::kPrior,
                          PositionNoise::kRests})
    if (s == ToString(n)) return n;
  throw UsageError(fmt::format("unknown position noise \"{}\"; expected correlated, independent, prior or rests", s));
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
    (s == Sensor::kGyro ? mc.gyro_source : mc.accel_source) = "prior";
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

const char* ToString(NoiseSource s) {
  switch (s) {
    case NoiseSource::kPrior: return "prior";
    case NoiseSource::kUnresolved: return "unresolved";
    case NoiseSource::kRestsAndPrior: return "rests+prior";
    case NoiseSource::kRests: break;
  }
  return "rests";
}

std::string RestNoiseOptions::Validate() const {
  if (!(min_value_to_sd > 0) || !std::isfinite(min_value_to_sd))
    return fmt::format("invalid option: min_value_to_sd = {} (1); expected > 0", min_value_to_sd);
  if (!(rate_tolerance > 0 && rate_tolerance < 1))
    return fmt::format("invalid option: rate_tolerance = {} (1); expected in (0, 1)", rate_tolerance);
  if (!(prior_relative_sd > 0) || !std::isfinite(prior_relative_sd))
    return fmt::format("invalid option: prior_relative_sd = {} (1); expected > 0", prior_relative_sd);
  return "";
}

namespace {
constexpr const char* kTermWords[3] = {"white", "bias instability", "random walk"};
double& Term(ChannelNoiseFigures& f, int j) {
  return j == 0 ? f.white_noise_density : j == 1 ? f.bias_instability : f.random_walk;
}
double Term(const ChannelNoiseFigures& f, int j) { return Term(const_cast<ChannelNoiseFigures&>(f), j); }
// σ²(τ) of strapcal's bias-instability process (the covariance's, §15.1) per
// unit of the fit's coefficient (0.664 B)²: about 1 from 3 s to 300 s, less
// below, where its Gauss–Markov components roll off. The second fit uses it
// so that a B dominant below 3 s (MEMS accelerometers) does not take a share
// of the white noise for a flat floor the process does not have.
double BiasInstabilityAllanShape(double tau) {
  const ChannelNoiseFigures unit{0.0, 1.0, 0.0};
  const AveragingWindow a{0, tau}, b{tau, 2 * tau};
  return (WindowMeanCovariance(unit, a, a, 0) - WindowMeanCovariance(unit, a, b, 0)) / (0.664 * 0.664);
}

// Whether the rests determine term j of an Allan fit (FitAllanTerms' order: 0 Q,
// 1 N, 2 B, 3 K, 4 R): it is the largest part of σ²(τ) at some τ and its value
// is at least `min_value_to_sd` of its 1-sigma. The value/σ of a term is
// 2c/σ_c, c its coefficient of σ²(τ) (the σ of √c is σ_c/(2√c)).
bool Determined(const AllanTerms& t, int j, double min_value_to_sd) {
  const AllanTerm* term[5] = {&t.quantization, &t.white_noise_density, &t.bias_instability, &t.random_walk,
                              &t.rate_ramp};
  return std::isfinite(term[j]->tau_min_s) && t.coefficients[j] > 0 && std::isfinite(t.coefficient_sd[j]) &&
         2 * t.coefficients[j] >= min_value_to_sd * t.coefficient_sd[j];
}

// The terms of the joint Allan fit (FitAllanTerms' bits: 1 Q, 2 N, 4 B, 8 K,
// 16 R) for a second fit of the rests' curve (docs/theory.md §15.8). The fit
// is non-negative: a term the process lacks comes out as max(0, X), positive
// on average, and takes that share from the terms beside it in τ (a spurious
// B or R made a determined K read 0.6σ low). Kept: Q and N always; K and R
// where the rests determine them (the `min_value_to_sd` rule of FitRestNoise);
// B where it is the largest part of σ²(τ) at some τ, and whenever no random
// walk is determined (then it is the flat slow term the covariance extends
// beyond the rests).
unsigned TermsTheCurveShows(const AllanTerms& t, double min_value_to_sd) {
  const bool b_shown = std::isfinite(t.bias_instability.tau_min_s) && t.coefficients[2] > 0;
  unsigned keep = 1u | 2u;
  if (Determined(t, 3, min_value_to_sd)) keep |= 8u;
  if (Determined(t, 4, min_value_to_sd)) keep |= 16u;
  if (b_shown || !(keep & 8u)) keep |= 4u;
  return keep;
}
}  // namespace

std::string TriadNoiseModel::Source() const {
  bool rests = false, prior = false, unresolved = false;
  for (const auto& term : source)
    for (NoiseSource s : term) {
      rests = rests || s == NoiseSource::kRests || s == NoiseSource::kRestsAndPrior;
      prior = prior || s == NoiseSource::kPrior || s == NoiseSource::kRestsAndPrior;
      unresolved = unresolved || s == NoiseSource::kUnresolved;
    }
  std::string out = rests && prior ? "rests and prior" : prior ? "prior" : "rests";
  if (unresolved) out += " (unresolved terms)";
  return out;
}

std::string TriadNoiseModel::Describe(const std::string& unit) const {
  const char* units[3] = {"/sqrt(Hz)", "", "/sqrt(s)"};
  std::string out;
  for (int j = 0; j < 3; ++j) {
    std::string src;
    for (int i = 0; i < 3; ++i) src += std::string(i ? "/" : "") + ToString(source[j][i]);
    if (source[j][0] == source[j][1] && source[j][1] == source[j][2]) src = ToString(source[j][0]);
    out += fmt::format("{}{} {:.3g}/{:.3g}/{:.3g} {}{} ({})", j ? ", " : "", kTermWords[j], Term(figures[0], j),
                       Term(figures[1], j), Term(figures[2], j), unit, units[j], src);
  }
  return out + fmt::format(" from {} rests of {:.3g} to {:.3g} s", rests, shortest_rest_s, longest_rest_s);
}

std::string RestNoiseResult::BriefReport() const {
  return fmt::format("noise of the position means: gyro from {}, accelerometer from {} ({} rests, {:.4g} Hz)",
                     gyro.Source(), accel.Source(), gyro.rests, sample_rate_hz);
}

std::string RestNoiseResult::FullReport() const {
  std::string out = BriefReport() + "\n";
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const TriadNoiseModel& m = Of(s);
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i)
        out += fmt::format("  {} {} {}: fit {:.4g} +- {:.2g}, used {:.4g} ({})\n", ToString(s), "xyz"[i],
                           kTermWords[j], Term(m.fitted[i], j), Term(m.fitted_sd[i], j), Term(m.figures[i], j),
                           ToString(m.source[j][i]));
  }
  for (const std::string& k : skipped) out += "  skipped: " + k + "\n";
  return out;
}

RestNoiseResult FitRestNoise(const Recording& rec, const std::vector<StaticInterval>& rests, const ImuModel& prior,
                             const RestNoiseOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  RestNoiseResult out;
  // The sample interval of each rest; the median one is the fit's τ₀.
  std::vector<double> dt;
  for (const StaticInterval& r : rests)
    if (r.i1 >= r.i0 + 3 && r.i1 <= rec.size()) dt.push_back((rec.t[r.i1 - 1] - rec.t[r.i0]) / double(r.i1 - r.i0 - 1));
  if (dt.empty()) throw Error("the noise model of the rests needs at least one rest of 3 samples or more");
  std::vector<double> sorted = dt;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double tau0 = sorted[sorted.size() / 2];
  if (!(tau0 > 0) || !std::isfinite(tau0)) throw Error("the rests' sample times do not increase");
  out.sample_rate_hz = 1.0 / tau0;
  std::vector<const StaticInterval*> used;
  for (std::size_t k = 0, d = 0; k < rests.size(); ++k) {
    const StaticInterval& r = rests[k];
    if (!(r.i1 >= r.i0 + 3 && r.i1 <= rec.size())) {
      out.skipped.push_back(fmt::format("rest {} \"{}\": {} samples, fewer than 3", k + 1, r.mean.label,
                                        r.i1 > r.i0 ? r.i1 - r.i0 : 0));
      continue;
    }
    if (std::abs(dt[d] - tau0) > o.rate_tolerance * tau0) {
      out.skipped.push_back(fmt::format("rest {} \"{}\": sample interval {:.6g} s, not the rests' {:.6g} s", k + 1,
                                        r.mean.label, dt[d], tau0));
      ++d;
      continue;
    }
    ++d;
    used.push_back(&r);
  }
  if (used.empty()) throw Error("no rest has the rests' common sample interval; the noise model needs uniform samples");
  AllanOptions ao;
  ao.sample_rate_hz = out.sample_rate_hz;
  ao.num_threads = 1;
  // The six channels' curves and term fits are independent: computed side by
  // side (ParallelFor, the same bits as one by one; the first channel's error
  // in gyro x, y, z, accel x, y, z order is the one thrown). Each channel
  // copies its rests' samples (8 B each): side by side only while those
  // copies are small (1 M samples), so a long recording's calibration never
  // holds more than one copy of an axis at a time (python test_zero_copy).
  std::size_t rest_samples = 0;
  for (const StaticInterval* r : used) rest_samples += r->i1 - r->i0;
  std::array<AllanCurve, 6> curves;
  ParallelFor(6, rest_samples <= (std::size_t{1} << 20) ? ThreadCount(0, 6) : 1u, [&](std::size_t ch) {
    const Sensor s = ch < 3 ? Sensor::kGyro : Sensor::kAccel;
    const int i = static_cast<int>(ch % 3);
    std::vector<std::vector<double>> samples;
    for (const StaticInterval* r : used) {
      std::vector<double> y(r->i1 - r->i0);
      for (std::size_t k = r->i0; k < r->i1; ++k) y[k - r->i0] = (s == Sensor::kGyro ? rec.gyro[k] : rec.accel[k])(i);
      samples.push_back(std::move(y));
    }
    std::vector<std::span<const double>> spans(samples.begin(), samples.end());
    AllanCurve c = PooledAllan(spans, ao, fmt::format("{} {}", ToString(s), "xyz"[i]), "counts");
    c.terms = FitAllanTerms(c, TermsTheCurveShows(c.terms, o.min_value_to_sd), BiasInstabilityAllanShape);
    curves[ch] = std::move(c);
  });
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    TriadNoiseModel& m = s == Sensor::kGyro ? out.gyro : out.accel;
    const TriadModel& spec = s == Sensor::kGyro ? prior.gyro : prior.accel;
    m.rests = used.size();
    m.shortest_rest_s = kInf;
    for (const StaticInterval* r : used) {
      const double len = (r->i1 - r->i0) * tau0;
      m.shortest_rest_s = std::min(m.shortest_rest_s, len);
      m.longest_rest_s = std::max(m.longest_rest_s, len);
    }
    for (int i = 0; i < 3; ++i) {
      const AllanCurve& c = curves[(s == Sensor::kGyro ? 0 : 3) + i];
      const ChannelNoiseFigures from_prior = NoiseInCounts(spec, i);
      for (int j = 0; j < 3; ++j) {
        // The joint fit's coefficient of N², (0.664 B)², K²/3 (docs/allan.md): a
        // weighted fit over every τ, where the IEEE reading of B (the minimum
        // point) is biased low by the scatter of the points it picks from.
        const double scale = j == 0 ? 1.0 : j == 1 ? 0.664 * 0.664 : 1.0 / 3.0;
        const double cj = c.terms.coefficients[j + 1], sd_cj = c.terms.coefficient_sd[j + 1];
        const double value = cj > 0 ? std::sqrt(cj / scale) : 0.0;
        const double sd = cj > 0 ? sd_cj / (2 * std::sqrt(cj * scale)) : kNaN;
        Term(m.fitted[i], j) = value;
        Term(m.fitted_sd[i], j) = sd;
        const bool determined = Determined(c.terms, j + 1, o.min_value_to_sd);
        // A prior with noise figures on this axis gives each term, 0 included
        // (a datasheet without random walk says there is none).
        const double p = Term(from_prior, j);
        const bool prior_has = !from_prior.Empty();
        NoiseSource src = determined ? NoiseSource::kRests : prior_has ? NoiseSource::kPrior : NoiseSource::kUnresolved;
        if (o.use == PositionNoise::kRests && src == NoiseSource::kPrior) src = NoiseSource::kUnresolved;
        if (o.use == PositionNoise::kPrior) src = NoiseSource::kPrior;
        m.source[j][i] = src;
        // Unresolved (no prior figure on this axis): the joint fit's value, biased
        // up by its non-negativity, so σ errs on the large side (docs/theory.md §15.7);
        // except the random walk, whose variance grows with the session, not the
        // rest: a value the rests cannot resolve, extrapolated from τ of half a
        // rest to the whole session, would correlate every position. Its share of
        // the Allan variance at the longest τ the rests hold goes to the bias
        // instability instead (flat beyond it), docs/theory.md §15.8.
        Term(m.figures[i], j) = src == NoiseSource::kPrior ? p : value;
        // A slow term the prior gives (> 0) and the rests fitted: the two
        // coefficients combined by the inverse of their variances, whatever the
        // draw, instead of the rests' value when it passes the rule above, which
        // took the high draws of a term at the edge of what the rests resolve
        // (docs/theory.md §15.8, eq. (63)). Both are readings of the unit's c:
        // the rests' within their fit's σ, the datasheet's within
        // prior_relative_sd of the unit's own c (the combined value, by a fixed
        // point), so a datasheet off by 2x either way weighs the same. A prior
        // of 0 has no scale for its spread: there the rule above stands.
        const double cp = scale * p * p;
        if (o.use == PositionNoise::kCorrelated && j >= 1 && prior_has && cp > 0 && cj > 0 && sd_cj > 0 &&
            std::isfinite(sd_cj)) {
          // The fixed point c = f(c) lies between c_r and c_p (f is a weighted
          // mean of them): found by bisection, since iterating f oscillates
          // where the rests resolve a value far below the datasheet's.
          const double wr = 1 / (sd_cj * sd_cj);
          auto f = [&](double x) {
            const double wp = 1 / std::pow(o.prior_relative_sd * x, 2);
            return (wr * cj + wp * cp) / (wr + wp);
          };
          double lo = std::min(cj, cp), hi = std::max(cj, cp);
          for (int it = 0; it < 100 && hi - lo > 1e-12 * hi; ++it) {
            const double mid = 0.5 * (lo + hi);
            (mid - f(mid) < 0 ? lo : hi) = mid;
          }
          Term(m.figures[i], j) = std::sqrt(0.5 * (lo + hi) / scale);
          m.source[j][i] = NoiseSource::kRestsAndPrior;
        }
        if (j == 2 && src == NoiseSource::kUnresolved && value > 0) {
          const double tau_max = c.tau_s.empty() ? 0.0 : c.tau_s.back();
          if (m.source[1][i] != NoiseSource::kPrior) {
            const double b = m.figures[i].bias_instability;
            m.figures[i].bias_instability = std::sqrt(b * b + value * value * tau_max / (3 * 0.664 * 0.664));
          }
          m.figures[i].random_walk = 0;
        }
      }
    }
  }
  return out;
}

MeanCovariance MeanCovarianceFromNoise(const std::vector<PositionMean>& positions, const RestNoiseResult& noise) {
  MeanCovariance mc;
  if (positions.empty()) return mc;
  const std::vector<AveragingWindow> win = WindowsOf(positions);
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const TriadNoiseModel& m = noise.Of(s);
    bool all_white = true;
    for (int i = 0; i < 3; ++i) all_white = all_white && m.figures[i].white_noise_density > 0;
    if (!all_white) continue;  // the matrix may be singular
    for (int i = 0; i < 3; ++i) mc.Of(s)[i] = SessionMeanCovariance(m.figures[i], win);
    (s == Sensor::kGyro ? mc.gyro_model : mc.accel_model) =
        m.Describe() + "; positions correlated in time (docs/theory.md §15)";
    (s == Sensor::kGyro ? mc.gyro_source : mc.accel_source) = m.Source();
  }
  return mc;
}

}  // namespace strapcal
