#pragma once
/// @file allan.hpp
/// Overlapping Allan deviation of rate-type signals (gyro rates, specific
/// forces) and the IEEE Std 952 noise terms read from it.
///
/// Model (docs/allan.md): with the integrated signal θ_k = τ₀ Σ_{i<k} y_i
/// (k = 0..N, N samples, sample interval τ₀) and τ = mτ₀,
///
///     σ²(τ) = Σ_{k=0}^{N−2m} (θ_{k+2m} − 2θ_{k+m} + θ_k)² / (2 τ² (N + 1 − 2m)).
///
/// Units: the samples are in any unit u (SI inside strapcal: rad/s for
/// gyros, m/s² for accelerometers); σ is then in u, τ in s. The noise terms
/// come out in u·s (Q), u·√s = u/√Hz (N), u (B), u/√s (K) and u/s (R).
#include <array>
#include <cstddef>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace strapcal {

/// How the averaging times τ = mτ₀ are chosen.
enum class TauSelection {
  kOctave,     ///< m = 1, 2, 4, 8, …
  kDecade,     ///< m = 1, 2, 4, 10, 20, 40, 100, … (as allantools "decade")
  kAll,        ///< every m = 1 … m_max: O(N²) work, only for short records
  kPerDecade,  ///< `taus_per_decade` log-spaced m per decade (duplicates removed)
  kList,       ///< exactly `tau_list_s` (each rounded to the nearest m)
};
/// "octave", "decade", "all", "<n>-per-decade" (kPerDecade), "list".
std::string ToString(TauSelection s);
/// Parses "octave", "decade", "all" or "<n>-per-decade" (n in 1..1000, stored
/// in `*per_decade`). Throws UsageError naming the accepted words otherwise.
TauSelection ParseTauSelection(const std::string& text, int* per_decade);

struct AllanOptions {
  double sample_rate_hz = std::numeric_limits<double>::quiet_NaN();  ///< 1/τ₀ (Hz); required, > 0
  TauSelection taus = TauSelection::kOctave;
  int taus_per_decade = 10;            ///< for kPerDecade (1/decade)
  std::vector<double> tau_list_s;      ///< for kList (s)
  /// Largest τ used by the automatic selections (s); the default (∞) means
  /// m_max = ⌊(N − 1)/2⌋. A finite value beyond the record is an error.
  double tau_max_s = std::numeric_limits<double>::infinity();
  /// Two-sided confidence level of adev_low..adev_high (1). Default: 1σ.
  double confidence = 0.682689492137086;
  int num_threads = 0;                 ///< worker threads; 0: std::thread::hardware_concurrency()
  bool fit_terms = true;               ///< fit the IEEE 952 terms (AllanCurve::terms)
  /// Called from worker threads with the fraction done (0..1); may be empty.
  std::function<void(double)> progress;
  /// Empty string when valid, else "invalid option: <field> = <value> (<unit>); expected <constraint>".
  std::string Validate() const;
};

/// One fitted IEEE 952 noise term. NaN where the term is absent.
struct AllanTerm {
  double value = std::numeric_limits<double>::quiet_NaN();  ///< coefficient (unit in `unit`)
  double sd = std::numeric_limits<double>::quiet_NaN();     ///< 1σ uncertainty (same unit)
  /// τ range where this term is the largest part of σ²(τ) in the joint fit and
  /// over which `value` was fitted (s); NaN when the term dominates nowhere.
  double tau_min_s = std::numeric_limits<double>::quiet_NaN();
  double tau_max_s = std::numeric_limits<double>::quiet_NaN();
  std::string unit;                                          ///< e.g. "rad/s/sqrt(Hz)"
};

/// The five terms of σ²(τ) = 3Q²/τ² + N²/τ + (0.664B)² + K²τ/3 + R²τ²/2.
struct AllanTerms {
  AllanTerm quantization;         ///< Q (u·s): σ = √3 Q/τ, slope −1
  AllanTerm white_noise_density;  ///< N (u/√Hz = u·√s): σ = N/√τ, slope −½; ARW or VRW
  AllanTerm bias_instability;     ///< B (u): min σ / 0.664, slope 0
  AllanTerm random_walk;          ///< K (u/√s): σ = K√(τ/3), slope +½; RRW or AccRW
  AllanTerm rate_ramp;            ///< R (u/s): σ = Rτ/√2, slope +1
  double chi2_per_dof = std::numeric_limits<double>::quiet_NaN();  ///< fit quality (1)
  /// σ²(τ) = Σ_p c_p τ^p of the joint fit, p = −2 … 2 (u² s^p); NaN before a fit.
  std::array<double, 5> coefficients{std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
                                     std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::quiet_NaN(),
                                     std::numeric_limits<double>::quiet_NaN()};
  /// 1σ of each joint-fit coefficient (u² s^p), from the covariance of the
  /// points as the term σ; NaN where the coefficient is 0 or before a fit.
  std::array<double, 5> coefficient_sd{std::numeric_limits<double>::quiet_NaN(),
                                       std::numeric_limits<double>::quiet_NaN(),
                                       std::numeric_limits<double>::quiet_NaN(),
                                       std::numeric_limits<double>::quiet_NaN(),
                                       std::numeric_limits<double>::quiet_NaN()};
};

/// The Allan deviation of one channel.
struct AllanCurve {
  std::string name;                 ///< channel name, e.g. "gx"
  std::string unit;                 ///< unit u of the samples, e.g. "rad/s"
  std::vector<double> tau_s;        ///< averaging time τ (s)
  std::vector<double> adev;         ///< overlapping Allan deviation σ(τ) (u)
  std::vector<double> adev_low;     ///< lower confidence bound (u)
  std::vector<double> adev_high;    ///< upper confidence bound (u)
  std::vector<double> edf;          ///< equivalent χ² degrees of freedom (1)
  std::vector<int> noise_alpha;     ///< noise type used for the EDF: 2 white PM, 0 white FM, −1 flicker FM, −2 RW FM
  std::vector<std::size_t> n_clusters;  ///< number of overlapping second differences N + 1 − 2m (1)
  /// τ₀, the sample interval (s); with n_clusters it lets the term fit use the
  /// covariance of the Allan variances (0: unknown, points taken as independent).
  double sample_interval_s = 0;
  AllanTerms terms;
};

/// A channel to analyse. `samples` are consumed: Allan() turns them into the
/// prefix sum in place so that no second copy of a long record is made.
struct AllanInput {
  std::string name;
  std::string unit = "rad/s";
  std::vector<double> samples;      ///< uniformly spaced samples (u)
};

struct AllanResult {
  std::vector<AllanCurve> channels;  ///< in input order
  double sample_rate_hz = 0;         ///< (Hz)
  std::size_t samples = 0;           ///< samples per channel (1)
};

/// Overlapping ADEV, confidence intervals and noise terms of every channel,
/// in one cache-blocked pass over each record for all τ, multi-threaded across
/// channels and pieces of the record; the numbers do not depend on the thread
/// count. Memory: the inputs themselves (overwritten) plus partial sums of at
/// most N/8 bytes a channel.
/// Throws Error for invalid options, channels of unequal length, records too
/// short for the requested τ and non-finite samples (naming the channel and
/// the sample index).
AllanResult Allan(std::vector<AllanInput> channels, const AllanOptions& options);
/// Convenience for one channel; copies `samples` (u).
AllanCurve Allan(std::span<const double> samples, const AllanOptions& options,
                 const std::string& name = "x", const std::string& unit = "rad/s");

/// The Allan deviation of one channel from several records of the same noise,
/// e.g. the rests of a calibration, whose constant inputs differ between them
/// (a second difference removes each one): at each τ = mτ₀ of `options` the
/// overlapping variances of the records long enough for it, pooled by their
/// cluster counts; the EDF is the sum of the records' (they are independent
/// records); confidence and terms as Allan() (FitAllanTerms, whose σ then
/// take the pooled curve as one record of the summed clusters). Records of
/// fewer than 3 samples are skipped. Throws Error when none is left, for
/// invalid options and non-finite samples.
AllanCurve PooledAllan(const std::vector<std::span<const double>>& records, const AllanOptions& options,
                       const std::string& name = "x", const std::string& unit = "rad/s");

/// The averaging factors m for `n` samples (1). Throws Error when the record is
/// too short for the requested τ.
std::vector<std::size_t> AllanAveragingFactors(std::size_t n, const AllanOptions& options);

/// Fits the IEEE 952 terms to a curve whose tau_s/adev/edf are filled.
/// `terms` selects the terms the fit may use (bit j for term j: 1 Q, 2 N,
/// 4 B, 8 K, 16 R; 31 all); the others are 0. `b_shape`, when given, is the
/// σ²(τ) of the bias-instability process per unit of its coefficient
/// (default 1 at every τ: the flat IEEE 952 floor).
AllanTerms FitAllanTerms(const AllanCurve& curve, unsigned terms = 31,
                         const std::function<double(double)>& b_shape = {});

/// Covariance of the overlapping Allan variance estimates σ̂²(m_i τ₀) and
/// σ̂²(m_j τ₀) of one record of `n_samples` samples (u⁴) for Gaussian noise
/// with σ²(τ) = Σ_p c_p τ^p, `c` as AllanTerms::coefficients (Q, N, B and K
/// terms; the rate ramp is deterministic and adds none). Overlapping estimates
/// at different τ share samples, so they are correlated; the diagonal is
/// 2σ⁴/edf. Derivation and approximations: docs/allan.md, "Term uncertainty".
/// NaN when m_i, m_j do not fit in the record.
double AllanVarianceCovariance(std::size_t m_i, std::size_t m_j, std::size_t n_samples, double tau0_s,
                               const std::array<double, 5>& c);

namespace detail {
/// AllanVarianceCovariance with the logarithms of its quadrature taken at
/// every node instead of from the cache its fits share (slower; the same
/// bits). For tests: the reference of the cached path.
double AllanVarianceCovarianceDirect(std::size_t m_i, std::size_t m_j, std::size_t n_samples, double tau0_s,
                                     const std::array<double, 5>& c);
}  // namespace detail

/// Equivalent degrees of freedom of the overlapping Allan variance for power-law
/// noise α (2, 1, 0, −1, −2), `n_phase` = N + 1 phase points and factor m
/// (NIST SP 1065 Table 5). At least 1.
double AllanEdf(std::size_t n_phase, std::size_t m, int alpha);
/// The p-quantile of the χ² distribution with `dof` > 0 degrees of freedom,
/// by Newton iteration on the regularized incomplete gamma function from a
/// Wilson–Hilferty start (relative error about 1e-12).
double ChiSquareQuantile(double p, double dof);

/// Result of CheckUniformSampling().
struct SamplingCheck {
  double sample_rate_hz = 0;   ///< (N − 1)/(t_last − t_first) (Hz)
  double interval_s = 0;       ///< mean interval (s)
  double jitter_s = 0;         ///< max |Δt − mean interval| (s)
};
/// Checks that `t` (s) is strictly increasing with intervals within
/// `tolerance` (relative, 1) of the mean. Throws Error reporting the jitter
/// otherwise.
SamplingCheck CheckUniformSampling(std::span<const double> t, double tolerance = 0.01);
/// Linear interpolation of `y` (u) sampled at `t` (s) onto the uniform grid
/// t₀ + k/rate, k = 0 … ⌊(t_last − t₀)·rate⌋.
std::vector<double> ResampleUniform(std::span<const double> t, std::span<const double> y,
                                    double sample_rate_hz);

/// The reading of an IEEE 952 term in engineering units, for reports:
/// rad/s → deg/sqrt(h), deg/h, deg/h/sqrt(h); m/s^2 → ug/sqrt(Hz), ug, ug/sqrt(s).
/// Returns false (leaving the outputs) for other units and for Q and R.
bool AllanTermEngineering(const std::string& channel_unit, const std::string& term,
                          double value, double* eng_value, std::string* eng_unit);

}  // namespace strapcal
