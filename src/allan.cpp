// Overlapping Allan deviation, EDF confidence intervals and IEEE 952 term fits.
// See include/strapcal/allan.hpp and docs/allan.md.
#include "strapcal/allan.hpp"
#include "strapcal/statistics.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <atomic>
#include <cctype>
#include <cmath>
#include <exception>
#include <fmt/format.h>
#include <mutex>
#include <thread>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kFlickerFloor = 0.664;  // σ_flat / B = √(2 ln2/π) = 0.6643 (IEEE 952)

// Exponents p of σ²(τ) = Σ c_p τ^p: Q, N, B, K, R.
constexpr int kPowers[5] = {-2, -1, 0, 1, 2};
// σ² coefficient c = kScale · term²: 3Q², N², (0.664B)², K²/3, R²/2.
constexpr double kScale[5] = {3.0, 1.0, kFlickerFloor * kFlickerFloor, 1.0 / 3.0, 0.5};

// ---------------------------------------------------------------- χ² quantile
double NormalQuantile(double p) {
  double lo = -40, hi = 40;
  for (int i = 0; i < 200 && hi - lo > 1e-15; ++i) {
    const double mid = 0.5 * (lo + hi);
    (0.5 * std::erfc(-mid / std::sqrt(2.0)) < p ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

// ---------------------------------------------------------------- helpers
std::string Num(double v) { return fmt::format("{:.6g}", v); }

unsigned ThreadCount(int requested, std::size_t jobs) {
  unsigned n = requested > 0 ? static_cast<unsigned>(requested) : std::max(1u, std::thread::hardware_concurrency());
  return static_cast<unsigned>(std::max<std::size_t>(1, std::min<std::size_t>(n, jobs)));
}

// Runs job(i) for i in [0, n) on `threads` threads; rethrows the first exception (lowest i).
template <class Job>
void ParallelFor(std::size_t n, unsigned threads, Job job) {
  std::atomic<std::size_t> next{0};
  std::mutex mu;
  std::size_t err_index = n;
  std::exception_ptr err;
  auto worker = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < n;) {
      try {
        job(i);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu);
        if (i < err_index) { err_index = i; err = std::current_exception(); }
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  if (err) std::rethrow_exception(err);
}

// Turns samples y_0..y_{N-1} into θ_1..θ_N (in sample units: Σ (y_i − ȳ)), θ_0 = 0
// implied. The mean is removed first (it does not change σ) so that θ stays
// small; the running sum is kept in long double and rounded once per element.
void PrefixInPlace(const std::string& name, std::vector<double>& y) {
  long double sum = 0;
  for (std::size_t i = 0; i < y.size(); ++i) {
    if (!std::isfinite(y[i]))
      throw Error(fmt::format("channel {}: sample {} is not finite ({})", name, i, y[i]));
    sum += y[i];
  }
  const long double mean = sum / static_cast<long double>(y.size());
  long double s = 0;
  for (double& v : y) {
    s += static_cast<long double>(v) - mean;
    v = static_cast<double>(s);
  }
}

// Σ_{k=0}^{N−2m} (θ_{k+2m} − 2θ_{k+m} + θ_k)² with p[k−1] = θ_k (k ≥ 1).
// Blocks of 2048 terms are summed in double with four accumulators and the
// block sums in long double.
long double SecondDifferenceSumSq(const double* p, std::size_t n, std::size_t m) {
  const double d0 = p[2 * m - 1] - 2.0 * p[m - 1];  // k = 0 (θ_0 = 0)
  long double total = static_cast<long double>(d0) * d0;
  const std::size_t count = n - 2 * m;  // k = 1 … N − 2m
  const double* a = p;
  const double* b = p + m;
  const double* c = p + 2 * m;
  constexpr std::size_t kBlock = 2048;
  for (std::size_t start = 0; start < count; start += kBlock) {
    const std::size_t end = std::min(count, start + kBlock);
    double s0 = 0, s1 = 0, s2 = 0, s3 = 0;
    std::size_t j = start;
    for (; j + 4 <= end; j += 4) {
      const double e0 = c[j] - 2.0 * b[j] + a[j];
      const double e1 = c[j + 1] - 2.0 * b[j + 1] + a[j + 1];
      const double e2 = c[j + 2] - 2.0 * b[j + 2] + a[j + 2];
      const double e3 = c[j + 3] - 2.0 * b[j + 3] + a[j + 3];
      s0 += e0 * e0;
      s1 += e1 * e1;
      s2 += e2 * e2;
      s3 += e3 * e3;
    }
    for (; j < end; ++j) {
      const double e = c[j] - 2.0 * b[j] + a[j];
      s0 += e * e;
    }
    total += static_cast<long double>((s0 + s1) + (s2 + s3));
  }
  return total;
}

int AlphaFromSlope(double slope) {  // slope of log σ vs log τ
  if (slope < -0.75) return 2;      // white PM: quantization
  if (slope < -0.25) return 0;      // white FM: angle/velocity random walk
  if (slope < 0.25) return -1;      // flicker FM: bias instability
  return -2;                        // random walk FM: rate random walk (and ramp)
}

// Noise type at each τ from the local slope of the measured curve (neighbours ±1).
std::vector<int> AlphaFromCurve(const AllanCurve& c) {
  const std::size_t n = c.tau_s.size();
  std::vector<int> alpha(n, 0);
  if (n < 2) return alpha;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t lo = i == 0 ? 0 : i - 1, hi = i + 1 == n ? i : i + 1;
    const double s = std::log(c.adev[hi] / c.adev[lo]) / std::log(c.tau_s[hi] / c.tau_s[lo]);
    alpha[i] = std::isfinite(s) ? AlphaFromSlope(s) : 0;
  }
  return alpha;
}

void FillConfidence(AllanCurve& c, std::size_t n_samples, double confidence) {
  const double p_lo = 0.5 * (1 - confidence), p_hi = 1 - p_lo;
  const std::size_t n = c.tau_s.size();
  c.edf.assign(n, kNaN);
  c.adev_low.assign(n, kNaN);
  c.adev_high.assign(n, kNaN);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t m = (n_samples + 1 - c.n_clusters[i]) / 2;
    const double edf = AllanEdf(n_samples + 1, m, c.noise_alpha[i]);
    c.edf[i] = edf;
    c.adev_low[i] = c.adev[i] * std::sqrt(edf / ChiSquareQuantile(p_hi, edf));
    c.adev_high[i] = c.adev[i] * std::sqrt(edf / ChiSquareQuantile(p_lo, edf));
  }
}

std::string TermUnit(const std::string& u, int power) {
  const bool rad = u == "rad/s", acc = u == "m/s^2";
  switch (power) {
    case -2: return rad ? "rad" : acc ? "m/s" : u + "*s";
    case -1: return u + "/sqrt(Hz)";
    case 0: return u;
    case 1: return rad ? "rad/s/sqrt(s)" : acc ? "m/s^2/sqrt(s)" : u + "/sqrt(s)";
    default: return rad ? "rad/s^2" : acc ? "m/s^3" : u + "/s";
  }
}

}  // namespace

// ---------------------------------------------------------------- public helpers
std::string ToString(TauSelection s) {
  switch (s) {
    case TauSelection::kOctave: return "octave";
    case TauSelection::kDecade: return "decade";
    case TauSelection::kAll: return "all";
    case TauSelection::kPerDecade: return "per-decade";
    case TauSelection::kList: return "list";
  }
  return "?";
}

TauSelection ParseTauSelection(const std::string& text, int* per_decade) {
  if (text == "octave") return TauSelection::kOctave;
  if (text == "decade") return TauSelection::kDecade;
  if (text == "all") return TauSelection::kAll;
  const std::string suffix = "-per-decade";
  if (text.size() > suffix.size() && text.ends_with(suffix)) {
    const std::string num = text.substr(0, text.size() - suffix.size());
    int n = 0;
    bool ok = !num.empty() && num.size() <= 4 && std::all_of(num.begin(), num.end(), [](unsigned char ch) { return std::isdigit(ch) != 0; });
    if (ok) n = std::stoi(num);
    if (ok && n >= 1 && n <= 1000) {
      if (per_decade) *per_decade = n;
      return TauSelection::kPerDecade;
    }
  }
  throw UsageError(fmt::format("invalid tau selection \"{}\"; expected octave, decade, all or <n>-per-decade (n = 1…1000)", text));
}

std::string AllanOptions::Validate() const {
  if (!(sample_rate_hz > 0) || !std::isfinite(sample_rate_hz))
    return fmt::format("invalid option: sample_rate_hz = {} (Hz); expected > 0", Num(sample_rate_hz));
  if (taus == TauSelection::kPerDecade && (taus_per_decade < 1 || taus_per_decade > 1000))
    return fmt::format("invalid option: taus_per_decade = {} (1/decade); expected 1…1000", taus_per_decade);
  if (taus == TauSelection::kList) {
    if (tau_list_s.empty()) return "invalid option: tau_list_s is empty (s); expected at least one tau";
    for (double t : tau_list_s)
      if (!(t > 0) || !std::isfinite(t))
        return fmt::format("invalid option: tau_list_s contains {} (s); expected > 0", Num(t));
  }
  if (!(tau_max_s > 0)) return fmt::format("invalid option: tau_max_s = {} (s); expected > 0", Num(tau_max_s));
  if (!(confidence > 0 && confidence < 1))
    return fmt::format("invalid option: confidence = {} (1); expected in (0, 1)", Num(confidence));
  if (num_threads < 0) return fmt::format("invalid option: num_threads = {}; expected >= 0", num_threads);
  return "";
}

std::vector<std::size_t> AllanAveragingFactors(std::size_t n, const AllanOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw Error(e);
  const double tau0 = 1.0 / o.sample_rate_hz;
  if (n < 3)
    throw Error(fmt::format("record too short: {} samples; need at least 3 for an Allan deviation", n));
  const std::size_t m_limit = (n - 1) / 2;  // at least 2 overlapping second differences
  auto too_short = [&](double tau) {
    return Error(fmt::format(
        "record too short for tau = {} s: {} samples at {} Hz ({} s) allow tau <= {} s", Num(tau), n,
        Num(o.sample_rate_hz), Num(n * tau0), Num(m_limit * tau0)));
  };
  std::vector<std::size_t> ms;
  if (o.taus == TauSelection::kList) {
    for (double t : o.tau_list_s) {
      const double mr = std::round(t / tau0);
      if (mr > static_cast<double>(m_limit)) throw too_short(t);
      ms.push_back(static_cast<std::size_t>(std::max(1.0, mr)));
    }
  } else {
    std::size_t m_max = m_limit;
    if (std::isfinite(o.tau_max_s)) {
      const double mr = std::floor(o.tau_max_s / tau0 + 1e-9);
      if (mr > static_cast<double>(m_limit)) throw too_short(o.tau_max_s);
      if (mr < 1) throw Error(fmt::format("invalid option: tau_max_s = {} (s); expected >= the sample interval {} s",
                                          Num(o.tau_max_s), Num(tau0)));
      m_max = static_cast<std::size_t>(mr);
    }
    switch (o.taus) {
      case TauSelection::kOctave:
        for (std::size_t m = 1; m <= m_max; m *= 2) ms.push_back(m);
        break;
      case TauSelection::kDecade:
        for (std::size_t d = 1; d <= m_max; d *= 10)
          for (std::size_t f : {1, 2, 4})
            if (d * f <= m_max) ms.push_back(d * f);
        break;
      case TauSelection::kAll:
        // Σ_m (N − 2m) operations: refuse the hours-long runs users report from linear τ grids.
        if (static_cast<double>(m_max) * static_cast<double>(n) > 1e11)
          throw Error(fmt::format("tau selection all on {} samples needs about {:.2g} operations; use octave, "
                                  "decade, <n>-per-decade or a smaller tau_max_s",
                                  n, static_cast<double>(m_max) * static_cast<double>(n)));
        for (std::size_t m = 1; m <= m_max; ++m) ms.push_back(m);
        break;
      case TauSelection::kPerDecade: {
        const double decades = std::log10(static_cast<double>(m_max));
        const int steps = static_cast<int>(std::floor(decades * o.taus_per_decade + 1e-9));
        for (int k = 0; k <= steps; ++k)
          ms.push_back(static_cast<std::size_t>(std::llround(std::pow(10.0, k / double(o.taus_per_decade)))));
        break;
      }
      case TauSelection::kList: break;
    }
  }
  std::sort(ms.begin(), ms.end());
  ms.erase(std::unique(ms.begin(), ms.end()), ms.end());
  return ms;
}

double AllanEdf(std::size_t n_phase, std::size_t m_in, int alpha) {
  const double N = static_cast<double>(n_phase), m = static_cast<double>(m_in);
  double edf;
  switch (alpha) {
    case 2: edf = (N + 1) * (N - 2 * m) / (2 * (N - m)); break;
    case 1: edf = std::exp(std::sqrt(std::log((N - 1) / (2 * m)) * std::log((2 * m + 1) * (N - 1) / 4))); break;
    case 0: edf = (3 * (N - 1) / (2 * m) - 2 * (N - 2) / N) * (4 * m * m / (4 * m * m + 5)); break;
    case -1:
      edf = m_in == 1 ? 2 * (N - 2) * (N - 2) / (2.3 * N - 4.9) : 5 * N * N / (4 * m * (N + 3 * m));
      break;
    default:
      edf = (N - 2) / (m * (N - 3) * (N - 3)) * ((N - 1) * (N - 1) - 3 * m * (N - 1) + 4 * m * m);
      break;
  }
  return std::isfinite(edf) ? std::max(1.0, edf) : 1.0;
}

double ChiSquareQuantile(double p, double dof) {
  if (!(p > 0 && p < 1) || !(dof > 0)) return kNaN;
  const double a = 0.5 * dof;
  // Wilson–Hilferty start, then safeguarded Newton on P(a, x/2) = p.
  const double z = NormalQuantile(p), h = 2.0 / (9.0 * dof);
  double x = dof * std::pow(std::max(1e-3, 1 - h + z * std::sqrt(h)), 3);
  double lo = 0, hi = std::max(2 * x, dof + 40 * std::sqrt(2 * dof) + 100);
  while (RegularizedGammaP(a, 0.5 * hi) < p) hi *= 2;
  for (int it = 0; it < 200; ++it) {
    const double f = RegularizedGammaP(a, 0.5 * x) - p;
    (f < 0 ? lo : hi) = x;
    const double log_pdf = (a - 1) * std::log(0.5 * x) - 0.5 * x - std::lgamma(a) - std::log(2.0);
    double next = x - f / std::exp(log_pdf);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::fabs(next - x) <= 1e-14 * x || hi - lo <= 1e-15 * hi) return next;
    x = next;
  }
  return x;
}

// ---------------------------------------------------------------- term fit
AllanTerms FitAllanTerms(const AllanCurve& curve) {
  AllanTerms out;
  AllanTerm* term[5] = {&out.quantization, &out.white_noise_density, &out.bias_instability, &out.random_walk,
                        &out.rate_ramp};
  for (int j = 0; j < 5; ++j) term[j]->unit = TermUnit(curve.unit, kPowers[j]);
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < curve.tau_s.size(); ++i)
    if (curve.adev[i] > 0 && std::isfinite(curve.adev[i]) && curve.edf[i] > 0) idx.push_back(i);
  const std::size_t n = idx.size();
  if (n == 0) return out;
  Eigen::VectorXd y(n), edf(n);
  Eigen::MatrixXd f(n, 5);
  for (std::size_t r = 0; r < n; ++r) {
    const std::size_t i = idx[r];
    y[r] = curve.adev[i] * curve.adev[i];
    edf[r] = curve.edf[i];
    for (int j = 0; j < 5; ++j) f(r, j) = std::pow(curve.tau_s[i], kPowers[j]);
  }
  // Weighted non-negative least squares of σ²: var(σ̂²) = 2σ⁴/edf, with σ⁴
  // taken from the model (iteratively reweighted; start from the data).
  Eigen::VectorXd model = y, coef = Eigen::VectorXd::Zero(5);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(5, 5);
  double chi2 = 0;
  int dof = 0;
  for (int iter = 0; iter < 6; ++iter) {
    Eigen::VectorXd w(n);
    for (std::size_t r = 0; r < n; ++r) w[r] = edf[r] / (2 * std::pow(std::max(model[r], 1e-3 * y[r]), 2));
    double best = std::numeric_limits<double>::infinity();
    Eigen::VectorXd best_coef = Eigen::VectorXd::Zero(5);
    Eigen::MatrixXd best_cov = Eigen::MatrixXd::Zero(5, 5);
    int best_k = 0;
    for (int mask = 1; mask < 32; ++mask) {  // exact NNLS over the 31 subsets
      std::vector<int> cols;
      for (int j = 0; j < 5; ++j)
        if (mask & (1 << j)) cols.push_back(j);
      const int k = static_cast<int>(cols.size());
      if (static_cast<std::size_t>(k) > n) continue;
      Eigen::MatrixXd a(n, k);
      Eigen::VectorXd scale(k);
      for (int c = 0; c < k; ++c) {
        a.col(c) = f.col(cols[c]).cwiseProduct(w.cwiseSqrt());
        scale[c] = a.col(c).norm();
        a.col(c) /= scale[c];
      }
      const Eigen::VectorXd b = y.cwiseProduct(w.cwiseSqrt());
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
      if (qr.rank() < k) continue;
      Eigen::VectorXd x = qr.solve(b);
      if ((x.array() < 0).any()) continue;
      const double sse = (a * x - b).squaredNorm();
      if (sse < best * (1 - 1e-12)) {
        best = sse;
        best_k = k;
        const Eigen::MatrixXd ata_inv = (a.transpose() * a).inverse();
        best_coef.setZero();
        best_cov.setZero();
        for (int c = 0; c < k; ++c) {
          best_coef[cols[c]] = x[c] / scale[c];
          for (int d = 0; d < k; ++d) best_cov(cols[c], cols[d]) = ata_inv(c, d) / (scale[c] * scale[d]);
        }
      }
    }
    if (!std::isfinite(best)) return out;
    coef = best_coef;
    cov = best_cov;
    chi2 = best;
    dof = static_cast<int>(n) - best_k;
    model = f * coef;
  }
  const double chi2_red = dof > 0 ? chi2 / dof : kNaN;
  out.chi2_per_dof = chi2_red;
  for (int j = 0; j < 5; ++j) out.coefficients[j] = coef[j];
  const double inflate = std::isfinite(chi2_red) ? std::max(1.0, chi2_red) : 1.0;
  // Dominance: the term with the largest share of the fitted σ² at each τ.
  std::vector<int> dom(n, -1);
  for (std::size_t r = 0; r < n; ++r) {
    double big = 0;
    for (int j = 0; j < 5; ++j)
      if (coef[j] * f(r, j) > big) { big = coef[j] * f(r, j); dom[r] = j; }
  }
  Eigen::VectorXd w(n);
  for (std::size_t r = 0; r < n; ++r) w[r] = edf[r] / (2 * model[r] * model[r]);
  for (int j = 0; j < 5; ++j) {
    AllanTerm& t = *term[j];
    double c = coef[j], var_c = cov(j, j) * inflate;
    std::vector<std::size_t> rows;
    for (std::size_t r = 0; r < n; ++r)
      if (dom[r] == j) rows.push_back(r);
    if (!rows.empty()) {
      t.tau_min_s = curve.tau_s[idx[rows.front()]];
      t.tau_max_s = curve.tau_s[idx[rows.back()]];
      // One-parameter weighted fit over the dominance range, the other terms
      // of the joint fit subtracted.
      double num = 0, den = 0;
      for (std::size_t r : rows) {
        const double resid = y[r] - (model[r] - coef[j] * f(r, j));
        num += w[r] * resid * f(r, j);
        den += w[r] * f(r, j) * f(r, j);
      }
      if (den > 0 && num > 0) {
        c = num / den;
        double chi = 0;
        for (std::size_t r : rows) {
          const double e = y[r] - (model[r] - coef[j] * f(r, j)) - c * f(r, j);
          chi += w[r] * e * e;
        }
        const double red = rows.size() > 1 ? chi / (rows.size() - 1) : 1.0;
        var_c = std::max(1.0, red) / den;
      }
    }
    if (c <= 0) {
      t.value = 0;
      continue;
    }
    t.value = std::sqrt(c / kScale[j]);
    t.sd = std::sqrt(var_c) / (2 * std::sqrt(c * kScale[j]));
    if (j == 2 && !rows.empty()) {  // IEEE 952: B = σ_min / 0.664 over the flat range
      std::size_t best = rows.front();
      for (std::size_t r : rows)
        if (y[r] < y[best]) best = r;
      const double s = std::sqrt(y[best]);
      t.value = s / kFlickerFloor;
      t.sd = s / std::sqrt(2 * edf[best]) / kFlickerFloor;
    }
  }
  return out;
}

// ---------------------------------------------------------------- main entry
AllanResult Allan(std::vector<AllanInput> channels, const AllanOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw Error(e);
  if (channels.empty()) throw Error("no channels to analyse");
  const std::size_t n = channels[0].samples.size();
  for (const auto& c : channels)
    if (c.samples.size() != n)
      throw Error(fmt::format("channels {} and {} differ in length: {} and {} samples", channels[0].name, c.name, n,
                              c.samples.size()));
  const std::vector<std::size_t> ms = AllanAveragingFactors(n, o);
  const double tau0 = 1.0 / o.sample_rate_hz;
  const std::size_t nc = channels.size(), nt = ms.size();

  // Progress in units of samples touched.
  const double total = static_cast<double>(n) * nc * (1 + nt);
  std::atomic<std::size_t> done{0};
  std::mutex progress_mu;
  auto report = [&](std::size_t work) {
    const std::size_t d = done.fetch_add(work) + work;
    if (o.progress) {
      std::lock_guard<std::mutex> lock(progress_mu);
      o.progress(std::min(1.0, d / total));
    }
  };

  ParallelFor(nc, ThreadCount(o.num_threads, nc), [&](std::size_t c) {
    PrefixInPlace(channels[c].name, channels[c].samples);
    report(n);
  });

  AllanResult res;
  res.sample_rate_hz = o.sample_rate_hz;
  res.samples = n;
  res.channels.resize(nc);
  for (std::size_t c = 0; c < nc; ++c) {
    AllanCurve& cv = res.channels[c];
    cv.name = channels[c].name;
    cv.unit = channels[c].unit;
    cv.tau_s.resize(nt);
    cv.adev.resize(nt);
    cv.n_clusters.resize(nt);
  }
  // Jobs: (channel, τ), largest m first is irrelevant (each is one pass of N − 2m).
  ParallelFor(nc * nt, ThreadCount(o.num_threads, nc * nt), [&](std::size_t job) {
    const std::size_t c = job / nt, i = job % nt, m = ms[i];
    const long double s = SecondDifferenceSumSq(channels[c].samples.data(), n, m);
    const std::size_t terms = n + 1 - 2 * m;
    AllanCurve& cv = res.channels[c];
    cv.tau_s[i] = m * tau0;
    cv.adev[i] = static_cast<double>(std::sqrt(s / (2.0L * m * m * terms)));
    cv.n_clusters[i] = terms;
    report(n - 2 * m);
  });

  for (AllanCurve& cv : res.channels) {
    cv.noise_alpha = AlphaFromCurve(cv);
    FillConfidence(cv, n, o.confidence);
    if (!o.fit_terms) continue;
    cv.terms = FitAllanTerms(cv);
    // Second pass: the noise type at each τ from the slope of the fitted model.
    bool any = false;
    for (std::size_t i = 0; i < nt; ++i) {
      double num = 0, den = 0;
      for (int j = 0; j < 5; ++j) {
        const double part = cv.terms.coefficients[j] * std::pow(cv.tau_s[i], kPowers[j]);
        if (!(part > 0)) continue;
        num += 0.5 * kPowers[j] * part;
        den += part;
      }
      if (den > 0) {
        cv.noise_alpha[i] = AlphaFromSlope(num / den);
        any = true;
      }
    }
    if (any) {
      FillConfidence(cv, n, o.confidence);
      cv.terms = FitAllanTerms(cv);
    }
  }
  return res;
}

AllanCurve Allan(std::span<const double> samples, const AllanOptions& options, const std::string& name,
                 const std::string& unit) {
  std::vector<AllanInput> in(1);
  in[0].name = name;
  in[0].unit = unit;
  in[0].samples.assign(samples.begin(), samples.end());
  return std::move(Allan(std::move(in), options).channels[0]);
}

// ---------------------------------------------------------------- sampling
SamplingCheck CheckUniformSampling(std::span<const double> t, double tolerance) {
  if (t.size() < 2) throw Error(fmt::format("record too short: {} timestamps; need at least 2", t.size()));
  double min_dt = std::numeric_limits<double>::infinity(), max_dt = -min_dt;
  for (std::size_t i = 1; i < t.size(); ++i) {
    const double dt = t[i] - t[i - 1];
    if (!(dt > 0))
      throw Error(fmt::format("timestamps are not increasing at sample {}: t = {} s after {} s", i, Num(t[i]),
                              Num(t[i - 1])));
    min_dt = std::min(min_dt, dt);
    max_dt = std::max(max_dt, dt);
  }
  SamplingCheck s;
  s.interval_s = (t.back() - t.front()) / static_cast<double>(t.size() - 1);
  s.sample_rate_hz = 1.0 / s.interval_s;
  s.jitter_s = std::max(max_dt - s.interval_s, s.interval_s - min_dt);
  if (s.jitter_s > tolerance * s.interval_s)
    throw Error(fmt::format(
        "timestamps are not uniform: mean interval {} s, jitter {} s ({:.3g} % of the interval) exceeds the "
        "tolerance of {:.3g} %; resample the record first",
        Num(s.interval_s), Num(s.jitter_s), 100 * s.jitter_s / s.interval_s, 100 * tolerance));
  return s;
}

std::vector<double> ResampleUniform(std::span<const double> t, std::span<const double> y, double rate) {
  if (t.size() != y.size() || t.size() < 2) throw Error("ResampleUniform: need at least 2 samples with timestamps");
  if (!(rate > 0)) throw Error(fmt::format("invalid option: sample_rate_hz = {} (Hz); expected > 0", Num(rate)));
  const std::size_t count = static_cast<std::size_t>(std::floor((t.back() - t.front()) * rate + 1e-9)) + 1;
  std::vector<double> out(count);
  std::size_t j = 0;
  for (std::size_t k = 0; k < count; ++k) {
    const double tk = t.front() + k / rate;
    while (j + 2 < t.size() && t[j + 1] < tk) ++j;
    const double u = (tk - t[j]) / (t[j + 1] - t[j]);
    out[k] = y[j] + std::clamp(u, 0.0, 1.0) * (y[j + 1] - y[j]);
  }
  return out;
}

bool AllanTermEngineering(const std::string& u, const std::string& term, double v, double* ev, std::string* eu) {
  using namespace units;
  if (u == "rad/s") {
    if (term == "white_noise_density") { *ev = v / kDegPerSqrtHour; *eu = "deg/sqrt(h)"; return true; }
    if (term == "bias_instability") { *ev = v / kDegPerHour; *eu = "deg/h"; return true; }
    if (term == "random_walk") { *ev = v / (kDegPerHour / 60.0); *eu = "deg/h/sqrt(h)"; return true; }
  } else if (u == "m/s^2") {
    if (term == "white_noise_density") { *ev = v / kMicroG; *eu = "ug/sqrt(Hz)"; return true; }
    if (term == "bias_instability") { *ev = v / kMicroG; *eu = "ug"; return true; }
    if (term == "random_walk") { *ev = v / kMicroG * 60.0; *eu = "ug/sqrt(h)"; return true; }
  }
  return false;
}

}  // namespace strapcal
