#pragma once
/// @file sigma_target.hpp
/// Is a calibration good enough to use? Each estimated term's reported 1σ
/// against a target σ (CLI --max-sigma TERM=VALUE), and, when a target is
/// missed because the rests are too short for their noise, the dwell per rest
/// that reaches it (docs/sigma_target.md, docs/theory.md §15.5).
///
/// A term's σ is the worst of its axes (entries), in the unit its name says:
/// scale factors in ppm of the scale factor, biases in µg (accelerometers, of
/// 9.80665 m/s²) or deg/h (gyros), misalignment in arcsec. Without a target a
/// term has its default: the widest factory tolerance of the IMU classes
/// strapcal handles (consumer MEMS). A σ above it means the calibration knows
/// the term worse than a datasheet does, and applying it is worse than not
/// calibrating.
///
/// The dwell model: the variance of a rest's mean is a white part N²/T (N
/// the white noise fitted to the rests, T the rest's length) that falls as
/// 1/T, and a slow part (bias instability, random walk, the prior's flicker
/// floor) that does not. A term's variance σ² is taken to split in the same
/// proportion f (the rests' white variance over their total), so lengthening
/// the rests until Σ 1/T falls by a factor α gives σ²(f α + 1 − f). When
/// target² ≤ (1 − f) σ², no dwell reaches the target: more rests do.
#include <optional>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"

namespace strapcal {

/// The terms a target can be set for; ToString gives the flag's name, with its unit.
enum class SigmaTerm {
  kAccelScale,         ///< "accel_scale_ppm"
  kAccelBias,          ///< "accel_bias_ug"
  kAccelMisalignment,  ///< "accel_misalignment_arcsec"
  kGyroScale,          ///< "gyro_scale_ppm"
  kGyroBias,           ///< "gyro_bias_degph"
  kGyroMisalignment,   ///< "gyro_misalignment_arcsec"
};
const char* ToString(SigmaTerm t);
/// Words for messages: "accelerometer scale factor", ...
const char* Describe(SigmaTerm t);
/// The unit of a term's figures: "ppm", "ug", "arcsec", "deg/h".
const char* UnitOf(SigmaTerm t);
/// Every term, in the order above.
std::vector<SigmaTerm> AllSigmaTerms();

/// A target: the largest 1σ accepted for a term (in the term's unit).
struct SigmaTarget {
  SigmaTerm term = SigmaTerm::kAccelScale;
  double value = 0;
  bool given = true;  ///< false: the default target (the term's widest factory tolerance)
};
/// Parses "TERM=VALUE", e.g. "accel_scale_ppm=200". Throws UsageError naming
/// the terms and units when TERM is unknown or VALUE is not a number > 0.
SigmaTarget ParseSigmaTarget(const std::string& text);
/// The default targets: scale factors 30000 ppm (3 %), misalignment 7200
/// arcsec (2°), accelerometer bias 100000 µg (100 mg), gyro bias 36000 deg/h
/// (10 deg/s): consumer MEMS tolerances, the widest strapcal handles.
SigmaTarget DefaultSigmaTarget(SigmaTerm t);
/// The target of each term: `given` where it names the term, else the default.
std::vector<SigmaTarget> SigmaTargets(const std::vector<SigmaTarget>& given);
/// "" when valid; else e.g. "--max-sigma accel_scale_ppm given twice".
std::string ValidateSigmaTargets(const std::vector<SigmaTarget>& given);

/// The σ of a term in a triad's calibration (the term's unit), the worst
/// axis or entry, and which (0-2; for misalignment row*3+column). nullopt
/// when the calibration does not estimate the term (no σ) or is of the other triad.
struct TermSigma {
  double sigma = 0;
  int axis = 0;
};
std::optional<TermSigma> SigmaOf(const TriadCalibration& c, SigmaTerm t);

/// A target missed: which term, by how much, and what to record.
struct SigmaShortfall {
  SigmaTarget target;
  TermSigma reached;
  /// Fraction of the rests' mean variance that is white noise (1), the f of
  /// the dwell model; 1 when the white noise is not known.
  double white_fraction = 1;
  /// True when the term comes from the turns (rotation integration's gyro
  /// scale factor and misalignment), not from the rests.
  bool from_turns = false;
  /// The dwell (s) each rest needs (rests longer than it are kept as they
  /// are); infinite when no dwell reaches the target; 0 when not computed.
  double needed_dwell_s = 0;
  /// 0-based indices of the rests shorter than needed_dwell_s.
  std::vector<std::size_t> short_rests;
  /// The message: its first line names the term, the σ reached and the
  /// target; the next lines name the rests (index, time span, duration) and
  /// what to record.
  std::string message;
};

/// One rest for the dwell model: its time span (s), its mean's total
/// variance and the white part of it (counts², the axis of the term).
struct RestVariance {
  double start_s = 0, end_s = 0;
  double total = 0, white = 0;
  std::string label;
};

/// The dwell each rest needs so that σ² (f α + 1 − f) = target² (the model
/// above), with Σ_p 1/max(T_p, D) = α Σ_p 1/T_p solved for D. Infinite when
/// target² ≤ (1 − f) σ². Fills needed_dwell_s, short_rests and message.
void ExplainShortfall(SigmaShortfall* s, const std::vector<RestVariance>& rests);

/// The first term, in AllSigmaTerms order, whose σ exceeds its target;
/// nullopt when every target is met. `gyro_by_turns`: the gyro scale factor
/// and misalignment come from turns (rotation integration).
std::optional<SigmaShortfall> FirstShortfall(const TriadCalibration* gyro, const TriadCalibration* accel,
                                             const std::vector<SigmaTarget>& targets, bool gyro_by_turns);

}  // namespace strapcal
