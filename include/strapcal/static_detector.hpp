#pragma once
/// @file static_detector.hpp
/// Detection of static intervals in a recording made by hand-placed poses
/// (Tedaldi et al. 2014, imu_tk's scheme), and the choice of the threshold.
///
/// Statistic: for each sample i, s(i) = ‖(var_x, var_y, var_z)‖ of the
/// accelerometer outputs over the centred window [i - h, i + h] (n - 1
/// divisor, window = 2h + 1 samples; unit²). Base level s_init is the same
/// statistic over the initial rest period [t0, t0 + init_s]. For a multiplier
/// k, sample i is static when s(i) < k·s_init; a run of static window centres
/// is an interval, `trim_s` is dropped at each end, and an interval shorter
/// than `min_duration_s` is dropped.
///
/// Choice of k: each multiplier gives a set of intervals; their means are fed
/// to the norm fit NormLM (m9) and the multiplier with the lowest reduced
/// chi-square chi2/dof is kept. chi2/dof compares like with like: every
/// candidate's value estimates the same quantity (the residual variance in
/// units of the measured noise of each mean), whatever its number of
/// intervals. imu_tk instead compares raw sums of squares over different
/// numbers of residuals, which favours fewer residuals. See docs/detect.md.
///
/// Also here: the JSON of a detection ("strapcal-intervals") and the session
/// template a detection gives (`strapcal detect --write-session`).
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "strapcal/calibration_result.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/session.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

/// Options of DetectStatic.
struct StaticDetectorOptions {
  /// Initial rest period that sets the base level (s); 0: the base level is
  /// the 10th percentile of the moving variance over the whole recording
  /// (recordings without a long first rest, e.g. six faces by hand).
  double init_s = 30.0;
  int window_samples = 101;        ///< variance window (samples), odd, >= 11
  std::vector<double> multipliers = {2, 3, 4, 5, 6, 7, 8, 9, 10};  ///< thresholds tried, times s_init (1)
  double min_duration_s = 1.0;     ///< shortest interval kept, after trimming (s)
  double trim_s = 0.25;            ///< dropped at each end of an interval (s)
  std::size_t min_intervals = 12;  ///< fewer intervals than this: the candidate is refused (1)
  /// Reference magnitude for the norm fit of the criterion (m/s^2 or the
  /// data's unit); chi2/dof does not depend on it.
  double reference = 9.80665;
  /// Norm model of the criterion's fit: "m9" (general poses) or "m6" (axis-
  /// aligned faces, where m9 is weak); or "stable": no fit, the middle of the
  /// longest run of multipliers that give the same number of intervals (six
  /// rests, too few for a norm fit to have degrees of freedom).
  std::string criterion_model = "m9";
  std::string Validate() const;    ///< empty when valid
};

/// What one multiplier gave.
struct ThresholdCandidate {
  double multiplier = 0;           ///< k (1)
  double threshold = 0;            ///< k·s_init (unit²)
  std::size_t intervals = 0;
  double chi2_per_dof = 0;         ///< criterion (1); +inf when refused
  bool usable = false;
  std::string note;                ///< why it was refused
};

/// Result of DetectStatic.
struct StaticDetection {
  double init_variance = 0;        ///< s_init (unit²)
  double multiplier = 0;           ///< chosen k (1)
  double threshold = 0;            ///< chosen k·s_init (unit²)
  std::vector<StaticInterval> intervals;     ///< of the chosen k, in time order
  std::vector<ThresholdCandidate> candidates;
  TriadCalibration accel_fit;      ///< the norm fit (m9, reference `reference`) of the chosen k
  std::string BriefReport() const; ///< "38 static intervals (multiplier 6, chi2/dof 1.3) ..."
};

/// Moving variance norm s(i) of the accelerometer outputs (unit²); entries
/// closer than h to either end are +inf.
std::vector<double> MovingVarianceNorm(std::span<const Eigen::Vector3d> x, int window_samples);

/// Each interval widened to the whole still span its detection proves: every
/// window centred in it was below the threshold, so every sample of those
/// windows was still; the interval [i0, i1) found after the edge trim grows
/// by options.trim_s and h = window_samples/2 at each end (never past the
/// recording or into a neighbour), then loses `session_trim_s` at each end, as a
/// session's window does; means recomputed, labels kept. Long rests of a FOG
/// then give the means of the session run (the detected rest alone is 2.5 s
/// shorter at 50 Hz).
std::vector<StaticInterval> WidenToStillSpan(const Recording& rec, const std::vector<StaticInterval>& intervals,
                                             const StaticDetectorOptions& options, double session_trim_s);

/// Axis-aligned ellipsoid fit of the position means to ‖(y - B)/K‖ = R
/// (linear least squares in [y², y, 1]): a starting point for the norm fit
/// that needs no factory values. K > 0 (a norm cannot see signs).
/// Throws Error when the means do not span an ellipsoid (too few or too
/// coplanar positions).
TriadModel EllipsoidPrior(Sensor sensor, const std::vector<PositionMean>& positions, double reference);

/// Detects static intervals and chooses the multiplier (see the file comment).
/// Throws Error for a recording shorter than the initial period, a non-finite
/// or zero base level, an initial period that is not at rest (the message
/// names when the motion starts and the --init that would fit), or when no
/// multiplier gives `min_intervals` intervals with a usable norm fit (one line
/// per group of thresholds that gave the same, and advice for what was found).
StaticDetection DetectStatic(const Recording& rec, const StaticDetectorOptions& options);
/// The same on samples read in passes (a FileSource: the recording is never
/// held): memory independent of its length beyond the window, the initial
/// period and the intervals (docs/detect.md#memory). Two passes with
/// init_s > 0; with init_s = 0 two or three more find the base level's
/// quantile. DetectStatic(rec) is this on a RecordingSource: one detector.
StaticDetection DetectStatic(SampleSource& source, const StaticDetectorOptions& options);

/// The JSON text of a detection (format "strapcal-intervals", version 1;
/// docs/detect.md). `source` names the recording; the units are those of its
/// gyro and accelerometer columns.
std::string ToJson(const StaticDetection& d, const std::string& source, ValueUnit gyro_unit, ValueUnit accel_unit);

/// How SessionTemplate() reads a recording's raw outputs.
struct SessionTemplateOptions {
  ValueUnit gyro_unit = ValueUnit::kCounts;   ///< unit of rec.gyro: physical units are rad/s after reading
  ValueUnit accel_unit = ValueUnit::kCounts;  ///< unit of rec.accel
  /// Factory values (counts to SI) for recordings in counts: the accelerometers'
  /// signs decide which axis is up, the gyros' scale turns the motions into
  /// angles. Both given: they become the template's nominal values.
  std::optional<TriadModel> gyro_prior, accel_prior;
  /// A rest whose specific force is within this angle of a body axis gets
  /// `up_axis` and `suggested_orientation` (deg).
  double axis_tolerance_deg = 10.0;
  std::vector<std::string> recording;  ///< the recording's file name(s) for the session's "recording"
};

/// A session template of a recording from its detected rests, for the user to
/// check and pass to `calibrate --session`: one position per interval (its
/// window in s, the mean accelerometer output and specific force (m/s^2: as
/// read, through the prior, or through the detection's own norm fit with
/// positive scale factors), and where the specific force is
/// near a body axis that axis as `up_axis` with ENU letters that put it up as
/// `suggested_orientation`; the heading is not known), and one rotation per
/// motion between consecutive rests (frame "body", the axis and angle of the
/// rotation integrated from the gyros with the bias interpolated between the
/// rests; only when the gyros are in physical units or a prior scales them).
/// No site: the user adds it, or gives it to calibrate. `notes` say what was
/// assumed.
Session SessionTemplate(const Recording& rec, const StaticDetection& d, const SessionTemplateOptions& options = {});
/// The same in one pass over `source` (the one DetectStatic read), holding
/// only the samples of the motions between the rests.
Session SessionTemplate(SampleSource& source, const StaticDetection& d, const SessionTemplateOptions& options = {});

}  // namespace strapcal
