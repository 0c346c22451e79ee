#pragma once
/// @file mean_covariance.hpp
/// The covariance of the position means across positions, from a noise model
/// of each channel: white noise N, bias instability B and random walk K
/// (docs/theory.md §15).
///
/// Bias instability is strapcal's documented process (simulator.hpp,
/// BiasInstabilityComponents): a sum of first-order Gauss–Markov components
/// whose Allan deviation is flat at 0.664 B from 3 s to 300 s. The mean of a
/// window then has an exact covariance with the mean of any other window:
/// positions close in time share the slow part of the bias, by an amount that
/// depends on the dwell and on the gap between them. A calibration estimates
/// the bias averaged over its windows (the session bias), so the covariance
/// the estimators use is that of each mean's error relative to it.
///
/// Units: figures in the unit u of the samples they describe (counts for the
/// estimators: N in u/√Hz, B in u, K in u/√s); times in s; covariances in u².
#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "strapcal/position_mean.hpp"
#include "strapcal/sensor_model.hpp"

namespace strapcal {

/// The noise model of the position means an estimator uses (CLI --position-noise).
enum class PositionNoise {
  /// Correlated across positions, from the noise model fitted to the rests
  /// themselves (FitRestNoise), each term the prior's figure where the rests
  /// do not determine it (docs/theory.md §15.7): generalized least squares, σ
  /// and Cramér–Rao bound from that covariance. The default.
  kCorrelated,
  /// Independent positions, each with its batch-means standard error and the
  /// fixed flicker floor (position_mean.hpp, FlickerFloor): the estimators of before.
  kIndependent,
  /// Correlated, from the prior's noise figures only (MeanCovarianceFromSpec).
  kPrior,
  /// Correlated, from the rests' fit only, also for terms they do not determine.
  kRests,
};
/// "correlated", "independent", "prior", "rests".
const char* ToString(PositionNoise n);
PositionNoise ParsePositionNoise(const std::string& s); ///< throws UsageError naming the words

/// Noise figures of one channel, in the unit u of its samples.
struct ChannelNoiseFigures {
  double white_noise_density = 0;  ///< N (u/√Hz): ARW or VRW
  double bias_instability = 0;     ///< B (u): Allan floor 0.664 B from 3 s to 300 s
  double random_walk = 0;          ///< K (u/√s): RRW or AccRW
  bool Empty() const { return !(white_noise_density > 0) && !(bias_instability > 0) && !(random_walk > 0); }
};

/// The figures of axis `axis` of a triad's specification (input units) in
/// counts: each times |scale factor|.
ChannelNoiseFigures NoiseInCounts(const TriadModel& spec, int axis);

/// An averaging window (s): its mean is (1/(end − start)) ∫ over it.
struct AveragingWindow {
  double start_s = 0, end_s = 0;
  double length_s() const { return end_s - start_s; }
};

/// The windows of position means: n samples from start_s to end_s stand for
/// [start_s − Δt/2, end_s + Δt/2], Δt = (end_s − start_s)/(n − 1). Throws
/// Error naming the position when a window is empty or not finite.
std::vector<AveragingWindow> WindowsOf(const std::vector<PositionMean>& positions);

/// Exact covariance (u²) of the means of one channel over windows a and b:
/// white noise N² |a ∩ b|/(|a||b|); each Gauss–Markov component (σ, τ) of the
/// bias instability σ² ∬ e^(−|t−s|/τ) / (|a||b|); random walk started at
/// `origin_s`, K² ∬ min(t, s) / (|a||b|) (docs/theory.md (50)–(52)).
double WindowMeanCovariance(const ChannelNoiseFigures& noise, const AveragingWindow& a, const AveragingWindow& b,
                            double origin_s);

/// P x P covariance (u²) of the errors of the window means relative to the
/// session bias (the slow part averaged over all windows, weighted by their
/// lengths w): C − a1ᵀ − 1aᵀ + c11ᵀ with a = C_slow w, c = wᵀ C_slow w
/// (docs/theory.md (53)). It does not depend on the random walk's origin.
Eigen::MatrixXd SessionMeanCovariance(const ChannelNoiseFigures& noise, const std::vector<AveragingWindow>& windows);

/// Covariance of the position means across positions, per triad and axis (the
/// axes' noises are independent): entry (p, q) of axis i is Cov(e_p,i, e_q,i),
/// e the error of a mean relative to the session bias (counts²). Positions in
/// the order of the means.
struct MeanCovariance {
  std::array<Eigen::MatrixXd, 3> gyro;   ///< P x P per gyro axis (counts²); empty when not known
  std::array<Eigen::MatrixXd, 3> accel;  ///< P x P per accelerometer axis (counts²)
  std::string gyro_model, accel_model;   ///< the noise model each came from, in words
  std::string gyro_source, accel_source; ///< TriadNoiseModel::Source(), or "prior" (MeanCovarianceFromSpec)
  const std::array<Eigen::MatrixXd, 3>& Of(Sensor s) const { return s == Sensor::kGyro ? gyro : accel; }
  std::array<Eigen::MatrixXd, 3>& Of(Sensor s) { return s == Sensor::kGyro ? gyro : accel; }
  /// True when the triad's three matrices are there.
  bool Has(Sensor s) const { return Of(s)[0].size() > 0 && Of(s)[1].size() > 0 && Of(s)[2].size() > 0; }
};

/// The covariance of `positions` from each triad's noise specification in
/// `spec` (input units, converted to counts by its scale factors). A triad
/// with no noise figure at all is left empty (its estimators then use the
/// standard errors of the means, as independent).
MeanCovariance MeanCovarianceFromSpec(const std::vector<PositionMean>& positions, const ImuModel& spec);

/// Checks a triad's covariance before an estimator uses it: three P x P finite
/// symmetric matrices with a positive diagonal. Throws Error naming `method`,
/// the axis and what is wrong.
void CheckMeanCovariance(const std::string& method, Sensor sensor, const std::array<Eigen::MatrixXd, 3>& covariance,
                         std::size_t positions);

/// The dwell (s) beyond which longer rests stop helping, per axis of `spec`:
/// the dwell at which the slow part (bias instability and random walk) of
/// the variance of the difference of two consecutive window means, `gap_s`
/// apart, equals its white part (docs/theory.md §15.5). Infinite without a
/// slow term; 0 without white noise.
Eigen::Vector3d DwellLimit(const TriadModel& spec, double gap_s = 10.0);

/// Where a noise term of a channel's model came from (FitRestNoise).
enum class NoiseSource {
  kRests,       ///< the Allan fit of the rests determines it
  kPrior,       ///< the rests do not determine it: the prior's figure
  kUnresolved,  ///< neither: the rests' joint-fit value (often 0), a lower estimate
  /// a slow term (B, K) with a prior figure > 0 and a fitted value: the two
  /// combined by the inverse of their variances (docs/theory.md §15.8, eq. (63))
  kRestsAndPrior,
};
const char* ToString(NoiseSource s);  ///< "rests", "prior", "unresolved", "rests+prior"

/// Options of FitRestNoise.
struct RestNoiseOptions {
  /// kCorrelated: the rule of docs/theory.md §15.7-15.8 (a slow term the prior
  /// gives is the rests' fit and the prior's figure combined, eq. (63); the
  /// others from the rests where they determine them, else the prior);
  /// kRests: never the prior; kPrior: the prior's figures only (the fit is
  /// still made and reported).
  PositionNoise use = PositionNoise::kCorrelated;
  /// A term is determined by the rests when it is the largest part of their
  /// pooled Allan variance at some τ and its value is at least this many of
  /// its 1σ (1). 4, not 2: the rule selects on the fitted value, so at 2 the
  /// terms it takes from the rests are the high draws of a term at the edge
  /// of what they resolve, and 2-5 % of the axes get a random walk that is
  /// not there (docs/theory.md §15.8).
  double min_value_to_sd = 4.0;
  /// The spread of a prior's bias instability and random walk about the
  /// unit's: the 1σ of its coefficient c = (0.664 B)² or K²/3 relative to
  /// the unit's c (1). 0.5: B within about 25 %; rests that resolve c to 10 %
  /// take 96 % of the weight, so they overrule a datasheet B off by 2x
  /// (docs/theory.md §15.8, eq. (63)).
  double prior_relative_sd = 0.5;
  /// Rests whose sample interval differs from the median rest's by more than
  /// this fraction are left out of the fit (1).
  double rate_tolerance = 0.01;
  std::string Validate() const;  ///< "" when valid
};

/// The noise model of one triad's position means, per axis (unit of the
/// samples: counts for the estimators). Terms: 0 white noise N (u/√Hz),
/// 1 bias instability B (u), 2 random walk K (u/√s).
struct TriadNoiseModel {
  std::array<ChannelNoiseFigures, 3> figures;    ///< used by the covariance (u)
  std::array<ChannelNoiseFigures, 3> fitted;     ///< the rests' Allan fit (u); NaN where it gave none
  std::array<ChannelNoiseFigures, 3> fitted_sd;  ///< its 1σ (u); NaN where it gave none
  std::array<std::array<NoiseSource, 3>, 3> source{};  ///< [term][axis]
  std::size_t rests = 0;        ///< rests in the fit
  double shortest_rest_s = 0;   ///< their lengths (s)
  double longest_rest_s = 0;
  /// "rests", "prior", "rests and prior", "rests (unresolved terms)", ... : what
  /// the terms came from, over the three axes (the result's noise_source).
  std::string Source() const;
  /// One line: each term's figures and source, e.g. "white 78.1/77.9/78.3
  /// counts/sqrt(Hz) (rests), bias instability 6.5/6.5/6.5 counts (prior), ...".
  std::string Describe(const std::string& unit = "counts") const;
};

/// Result of FitRestNoise.
struct RestNoiseResult {
  TriadNoiseModel gyro, accel;
  double sample_rate_hz = 0;   ///< of the rests (Hz)
  std::vector<std::string> skipped;  ///< rests left out of the fit, with why
  const TriadNoiseModel& Of(Sensor s) const { return s == Sensor::kGyro ? gyro : accel; }
  std::string BriefReport() const;  ///< one line per triad: its source
  std::string FullReport() const;   ///< per triad and axis: fit ± 1σ, prior, used, source
};

/// The noise model of the position means fitted to the recording's own rests
/// (docs/theory.md §15.7): per channel, the rests' overlapping Allan variances
/// pooled (PooledAllan) and the IEEE 952 terms fitted to them (FitAllanTerms);
/// each term taken from that fit where the rests determine it, else from
/// `prior` (its figures in input units times |scale factor|, counts), as
/// `options.use` says. Throws Error when fewer than one rest has 3 samples,
/// UsageError for invalid options.
RestNoiseResult FitRestNoise(const Recording& rec, const std::vector<StaticInterval>& rests, const ImuModel& prior,
                             const RestNoiseOptions& options = {});

/// The covariance of `positions` from a fitted noise model (the figures each
/// triad uses). A triad without white noise on every axis is left empty.
MeanCovariance MeanCovarianceFromNoise(const std::vector<PositionMean>& positions, const RestNoiseResult& noise);

}  // namespace strapcal
