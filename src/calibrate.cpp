#include "strapcal/calibrate.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iterator>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/known_attitude.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/paths.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/position_mean.hpp"
#include "strapcal/rate_table.hpp"
#include "enum_words.hpp"

namespace strapcal {
namespace {

constexpr const char* kGravityAdvice = "give --gravity G (m/s^2) or --latitude DEG [--height M] for normal gravity";

constexpr SensorChoice kSensorChoices[] = {SensorChoice::kAuto, SensorChoice::kGyro, SensorChoice::kAccel,
                                           SensorChoice::kBoth};
constexpr GyroMethod kGyroMethods[] = {GyroMethod::kAuto, GyroMethod::kMethod, GyroMethod::kRotationIntegration,
                                       GyroMethod::kNone};
constexpr Method kMethods[] = {Method::kNormIterative, Method::kNormLM, Method::kTiltAided, Method::kRate,
                               Method::kKnownAttitude, Method::kSixPosition, Method::kPos24, Method::kSystematic};

// The site of a calibration, and what of it is known.
struct SiteInfo {
  Site site;
  bool gravity = false, latitude = false;
};

SiteInfo ResolveSite(const std::optional<Site>& given, const CalibrateOptions& o) {
  SiteInfo r;
  if (given && !o.latitude_deg && !o.height_m) {
    r.site = *given;
    if (o.gravity_mps2) {
      r.site = Site::At(given->latitude_deg, given->height_m, o.gravity_mps2);
      r.site.earth_rate_radps = given->earth_rate_radps;
    }
    r.gravity = r.latitude = true;
    return r;
  }
  if (o.latitude_deg || given) {
    const double lat = o.latitude_deg ? *o.latitude_deg : given->latitude_deg;
    const double h = o.height_m ? *o.height_m : (given && !o.latitude_deg ? given->height_m : 0.0);
    r.site = Site::At(lat, h, o.gravity_mps2);
    if (given) r.site.earth_rate_radps = given->earth_rate_radps;
    r.gravity = r.latitude = true;
    return r;
  }
  if (o.gravity_mps2) {
    r.site = Site::At(0.0, o.height_m.value_or(0.0), o.gravity_mps2);
    r.gravity = true;
  }
  return r;
}

// Everything a run needs once its windows are averaged.
struct Run {
  const Recording& rec;
  const Session* session;            // nullptr for detected rests
  std::vector<StaticInterval> intervals;
  SiteInfo site;
  const CalibrateOptions& o;
  std::optional<TriadModel> prior[2];  // gyro, accel (session nominal or the user's)
  ImuModel spec;                       // noise specification (zero where no prior)
  bool detected = false;
  CalibrationResult r;
  std::vector<std::string> left_out;   // --model auto: terms the design could not identify, and what to record
  MeanCovariance mean_cov;             // of the means across positions (empty: independent)

  std::vector<PositionMean> Means() const {
    std::vector<PositionMean> m;
    for (const auto& iv : intervals) m.push_back(iv.mean);
    return m;
  }
  const std::optional<TriadModel>& PriorOf(Sensor s) const { return prior[s == Sensor::kGyro ? 0 : 1]; }
  std::string Source() const { return session && !session->source.empty() ? session->source : rec.source; }
};

// Stores a triad; false (and the result's status) when it did not converge.
bool Keep(Run& run, TriadCalibration c) {
  const bool ok = c.converged();
  if (!ok) {
    run.r.status = c.status;
    run.r.message = c.message;
    if (c.status == CalibrationStatus::kNoConvergence)
      run.r.message += "; --keep-unconverged writes the unconverged estimate";
  }
  (c.sensor == Sensor::kGyro ? run.r.gyro : run.r.accel) = std::move(c);
  return ok;
}

// --model auto: given, or the default on detected rests (a recording without a session).
bool AutoModel(const Run& run) { return run.o.model == "auto" || (run.o.model.empty() && !run.session); }

NormModel NormModelOf(const Run& run) {
  if (!run.o.model.empty() && run.o.model != "auto") return ParseNormModel(run.o.model);
  return run.detected ? NormModel::kM9 : NormModel::kM6;
}

// The prior of a norm method: the given one, or for accelerometers an
// ellipsoid fit of the means (positive scale factors: the norm cannot see signs).
TriadModel NormPrior(Run& run, Sensor s, const std::vector<PositionMean>& means) {
  if (const auto& p = run.PriorOf(s)) return *p;
  if (s == Sensor::kGyro)
    throw UsageError(fmt::format("{}: the norm gyro calibration starts from the gyros' factory scale factors and takes "
                                 "their signs from them: give --prior (or nominal values in the session), or "
                                 "--gyro-method rotation-integration", ToString(run.o.method)));
  run.r.warnings.push_back("no accelerometer prior: the scale factors are taken positive (a norm cannot see their "
                           "signs); give --prior with the factory signs if any is negative");
  return EllipsoidPrior(Sensor::kAccel, means, run.site.site.gravity_mps2);
}

NormOptions NormOptionsOf(const Run& run) {
  NormOptions no;
  no.model = NormModelOf(run);
  no.max_iterations = run.o.max_iterations;
  no.accept_weak_design = run.o.accept_weak_design;
  if (run.site.latitude) no.latitude_deg = run.site.site.latitude_deg;
  return no;
}

// `no` with the covariance of the means of triad `s` (docs/theory.md §15).
NormOptions WithCovariance(NormOptions no, const Run& run, Sensor s) {
  no.mean_covariance = run.mean_cov.Of(s);
  return no;
}

// Why a design did not identify a model, in a few words.
std::string DesignShortfall(const DesignAnalysis& d) {
  if (d.singular) return fmt::format("rank {} of {}", d.rank, d.n_parameters);
  return fmt::format("largest dilution {:.3g} above 10", d.dilution.maxCoeff());
}

// What recording gets the terms of `richer` that `chosen` leaves out (a norm
// design); `shortfall` says why the rests did not identify it.
std::string NormLeftOut(Sensor s, NormModel richer, NormModel chosen, const std::string& shortfall) {
  const std::string why = fmt::format("the rests do not identify model {} ({}), so model {} was fitted", ToString(richer),
                                      shortfall, ToString(chosen));
  if (shortfall.find("fewer than 3 left") != std::string::npos)
    return fmt::format("{} terms of model {}: {}; record at least {} rests", s == Sensor::kGyro ? "gyro" : "accelerometer",
                       ToString(richer), why, ParameterCount(richer) + 3);
  if (s == Sensor::kGyro)
    return fmt::format("gyro misalignment: {}; it needs rests with pairs of axes sharing Earth rate (tilted toward the "
                       "Earth's axis), or turns between the rests (rotation integration)", why);
  if (richer == NormModel::kM12q)
    return fmt::format("accelerometer quadratic terms: {}; they need rests at intermediate tilts (each axis at several "
                       "angles to gravity, not only 0 and 1 g), e.g. the multi-pose procedure", why);
  return fmt::format("accelerometer misalignment: {}; it needs the face identities (--procedure ferraris: known "
                     "attitude on the six faces) or tilted rests (pairs of axes sharing gravity, e.g. 45 deg about a "
                     "horizontal axis)", why);
}

// The norm options of one triad: with --model auto, the richest model whose
// design the means identify (docs/theory.md §5.4: no singular direction, every
// dilution within max_dilution) with at least 3 rests more than its
// parameters (so that its chi2 can check it); the richer ones go to run.left_out.
NormOptions NormOptionsFor(Run& run, Sensor s, const std::vector<PositionMean>& means, double R,
                           const TriadModel& prior) {
  NormOptions no = NormOptionsOf(run);
  if (!AutoModel(run)) return no;
  if (run.o.method == Method::kNormIterative) {
    no.model = NormModel::kM6;  // the paper's iteration has no other model
    return no;
  }
  std::vector<NormModel> models = {NormModel::kM12q, NormModel::kM9, NormModel::kM6};
  if (s == Sensor::kGyro) models.erase(models.begin());  // a quadratic at Earth rate is never seen
  std::vector<std::pair<NormModel, std::string>> refused;
  for (NormModel m : models) {
    no.model = m;
    if (m == NormModel::kM6) break;  // the last resort: its own check refuses it, as before
    if (means.size() < static_cast<std::size_t>(ParameterCount(m) + 3)) {
      refused.emplace_back(m, fmt::format("{} rests for {} parameters: fewer than 3 left to check the fit", means.size(),
                                          ParameterCount(m)));
      continue;
    }
    NormOptions trial = no;
    trial.accept_weak_design = false;
    const DesignAnalysis d = AnalyzeDesign(s, means, R, prior, trial);
    if (!d.singular && !d.weak) break;
    refused.emplace_back(m, DesignShortfall(d));
  }
  // Name the first term group that is missing (m9's misalignment before m12q's quadratic).
  for (auto it = refused.rbegin(); it != refused.rend(); ++it) {
    run.left_out.push_back(NormLeftOut(s, it->first, no.model, it->second));
    if (s == Sensor::kAccel && it->first == NormModel::kM9) break;  // m12q also needs m9's terms: one message
  }
  // Identified is not enough: the data must also support the richer terms.
  // Akaike's criterion against the next model down: the terms must lower chi2
  // by more than 2 per term, with chi2 in units of the richer fit's own scatter
  // when that rejects the noise model (chi2/dof > 1: the rests' sigma is then
  // too small, and a raw chi2 drop would take noise for terms). Else the terms
  // fit the noise, and the file, applied to other data, is worse for them.
  while (no.model != NormModel::kM6) {
    const NormModel lower = no.model == NormModel::kM12q ? NormModel::kM9 : NormModel::kM6;
    NormOptions nl = no;
    nl.model = lower;
    const TriadCalibration rich = NormLM(s, means, R, prior, WithCovariance(no, run, s));
    if (rich.error_floor) {  // both at the richer fit's error per rest (docs/theory.md §15.10)
      nl.error_floor.mode = ErrorFloorMode::kGiven;
      nl.error_floor.given = rich.error_floor->value;
    }
    const TriadCalibration low = NormLM(s, means, R, prior, WithCovariance(nl, run, s));
    if (!rich.converged() || !low.converged() || rich.dof <= 0) break;
    const int k = ParameterCount(no.model) - ParameterCount(lower);
    const bool floor = rich.error_floor && low.error_floor;
    const double scale = floor ? 1.0 : std::max(1.0, rich.chi2 / rich.dof);
    const double drop = floor ? low.error_floor->chi2 - rich.error_floor->chi2 : (low.chi2 - rich.chi2) / scale;
    if (drop > 2.0 * k) break;
    run.left_out.push_back(fmt::format(
        "{} {} of model {}: identified, but not supported by the data (chi2 {:.1f} with them, {:.1f} without{}: a "
        "drop of {:.1f} for {} terms, not above 2 per term), so model {} was fitted; record more rests if the terms "
        "are real",
        s == Sensor::kGyro ? "gyro" : "accelerometer", no.model == NormModel::kM12q ? "quadratic terms" : "misalignment",
        ToString(no.model), floor ? rich.error_floor->chi2 : rich.chi2, floor ? low.error_floor->chi2 : low.chi2,
        floor    ? fmt::format(", each rest with the error floor {:.3g} {} of model {}", rich.error_floor->value,
                               InputUnit(s), ToString(no.model))
        : scale > 1.0 ? fmt::format(", in units of the fit's scatter chi2/dof = {:.2f}", scale)
                      : std::string(),
        drop, k,
        ToString(lower)));
    no.model = lower;
  }
  return no;
}

// Known-attitude with --model auto: second order where the faces separate
// it, else misalignment, else bias and scale factor; what was dropped goes to run.left_out.
// `ko->model` is set to the model fitted.
KnownAttitudeResult KnownAttitudeAuto(Run& run, const std::vector<PositionMean>& means, KnownAttitudeOptions* ko) {
  const KnownAttitudeModel models[] = {KnownAttitudeModel::kSecondOrder, KnownAttitudeModel::kMisalignment,
                                       KnownAttitudeModel::kBiasScale};
  const char* sensor = ko->sensor == Sensor::kGyro ? "gyro" : "accelerometer";
  std::string refused;
  for (KnownAttitudeModel m : models) {
    ko->model = m;
    try {
      KnownAttitudeResult r = KnownAttitudeCalibrate(means, run.site.site, *ko);
      if (!refused.empty())
        run.left_out.push_back(fmt::format("{} {}: the positions do not identify it, so model {} was fitted; "
                                           "record more attitudes (each axis up and down, and tilted between)",
                                           sensor, refused, ToString(m)));
      if (!r.second_order_dropped.empty()) {
        std::string axes;
        for (int i : r.second_order_dropped) axes += std::string(axes.empty() ? "" : ", ") + "xyz"[i];
        run.left_out.push_back(fmt::format("{} second-order term on axis {}: the positions cannot separate it from "
                                           "bias and scale factor; record that axis at more than two inputs (up, "
                                           "down and tilted)", sensor, axes));
      }
      return r;
    } catch (const Error& e) {
      if (m == KnownAttitudeModel::kBiasScale) throw;
      refused = fmt::format("model {} ({})", ToString(m), e.what());
    }
  }
  throw Error("unreachable");
}

// The accelerometer calibration that tilt-aided and rotation integration use.
bool AccelForGyro(Run& run, const std::vector<PositionMean>& means, const NormOptions& no, TriadCalibration* acc) {
  if (run.o.accel_calibration) {
    *acc = *run.o.accel_calibration;
    return true;
  }
  if (run.r.accel) {
    *acc = *run.r.accel;
    return true;
  }
  const TriadModel prior = NormPrior(run, Sensor::kAccel, means);
  NormOptions oa = AutoModel(run) ? NormOptionsFor(run, Sensor::kAccel, means, run.site.site.gravity_mps2, prior) : no;
  if (oa.model == NormModel::kM12q && !AutoModel(run)) oa.model = NormModel::kM9;
  TriadCalibration c = NormLM(Sensor::kAccel, means, run.site.site.gravity_mps2, prior, WithCovariance(oa, run, Sensor::kAccel));
  if (!c.converged() && run.o.method == Method::kTiltAided)
    c.message += "\ntilt-aided takes the vertical from the accelerometers: calibrate them on a design that sees them "
                 "(e.g. best6 or paper24) and give that result with --accel-calibration FILE";
  *acc = c;
  return Keep(run, std::move(c));
}

// A gyro g-sensitivity G into the result, refitted on the rests with the
// fitted gyro map (rad/s per m/s^2, the Earth rate's vertical part removed
// when the latitude is known, its horizontal part in the weights: docs/theory.md
// §9.6); the file's bias becomes the bias at zero specific force, since apply
// subtracts G f itself, in bias_sd and in the covariance's B entries.
// What the fit of G knows from a fitted gyro map and the site (docs/theory.md §9.6).
GSensitivityEarth EarthOf(const Run& run, const TriadCalibration* gyro) {
  GSensitivityEarth earth;
  const Eigen::Matrix3d e = gyro->misalignment.value_or(Eigen::Matrix3d::Zero());
  earth.gyro_map = (Eigen::Matrix3d::Identity() + e).inverse() * gyro->scale_factor.cwiseInverse().asDiagonal();
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      earth.gyro_map_relative_sd(i, j) = i == j ? gyro->scale_factor_sd(i) / std::abs(gyro->scale_factor(i))
                                                : gyro->misalignment_sd.value_or(Eigen::Matrix3d::Zero())(i, j);
  earth.earth_rate_radps = run.site.site.earth_rate_radps;
  earth.gravity_mps2 = run.site.site.gravity_mps2;
  if (run.site.latitude) earth.latitude_deg = run.site.site.latitude_deg;
  return earth;
}

void SetGSensitivity(const Run& run, TriadCalibration* gyro, const TriadCalibration& acc) {
  const GSensitivityEarth earth = EarthOf(run, gyro);
  const GSensitivityFit gs = GyroGSensitivityFromRests(run.intervals, acc, &earth);
  gyro->g_sensitivity = *gs.g_si;
  gyro->g_sensitivity_sd = *gs.g_si_sd;
  gyro->bias = gs.b0;
  gyro->bias_sd = gs.b0_sd;
  for (int i = 0; i < 3; ++i) {
    const auto it = std::find(gyro->parameter_names.begin(), gyro->parameter_names.end(), std::string("B_") + "xyz"[i]);
    if (it == gyro->parameter_names.end()) continue;
    const Eigen::Index k = it - gyro->parameter_names.begin();
    if (k >= gyro->covariance.rows()) continue;
    // b0 comes from the rests' means alone, not from the integration: uncorrelated with the map.
    gyro->covariance.row(k).setZero();
    gyro->covariance.col(k).setZero();
    gyro->covariance(k, k) = gs.b0_sd(i) * gs.b0_sd(i);
  }
  if (!run.site.latitude)
    gyro->model_notes.push_back(fmt::format(
        "gyro g-sensitivity: the latitude is not known, so the diagonal of G holds the Earth rate's vertical "
        "component (up to {:.3g} (rad/s)/(m/s^2), in its sigma); give --latitude to remove it",
        earth.earth_rate_radps / earth.gravity_mps2));
}

// What the file gives when applied, next to the fitted residual (issue: accuracy that survives apply).
void SetAppliedResidual(const Run& run, TriadCalibration* gyro, const TriadCalibration& acc) {
  if (!gyro->converged()) return;
  double s = 0;
  const std::vector<double> r = AppliedGravityResiduals(run.rec, run.intervals, *gyro, acc);
  for (double x : r) s += x * x;
  if (!r.empty()) gyro->applied_residual_rms_rad = std::sqrt(s / static_cast<double>(r.size()));
}

void RunRotationIntegration(Run& run, const std::vector<PositionMean>& means, const NormOptions& no) {
  TriadCalibration acc;
  if (!AccelForGyro(run, means, no, &acc)) return;
  RotationIntegrationOptions ro;
  ro.bias = run.o.gyro_bias;
  // g-sensitivity, when the rests identify it and a hold-out confirms it.
  std::optional<GSensitivityChoice> gs = ChooseGyroGSensitivity(run.intervals, acc);
  const Eigen::Matrix3d g_counts = gs ? gs->fit.g : Eigen::Matrix3d::Zero();
  const auto& gp = run.PriorOf(Sensor::kGyro);
  std::optional<TriadCalibration> first;
  if (gs && run.site.latitude) {
    // Chosen on the rests less the vertical Earth rate, through a map fitted without G (§9.6).
    first = RotationIntegrationGyro(run.rec, run.intervals, acc, ro, gp ? &*gp : nullptr);
    if (first->converged()) {
      const GSensitivityEarth earth = EarthOf(run, &*first);
      gs = ChooseGyroGSensitivity(run.intervals, acc, &earth);
    }
  }
  // The motions take G as first fitted: through a motion the vertical Earth rate is sensed.
  if (gs && gs->used) ro.g_sensitivity_counts = g_counts;
  TriadCalibration gyro = first && !(gs && gs->used)
                              ? std::move(*first)
                              : RotationIntegrationGyro(run.rec, run.intervals, acc, ro, gp ? &*gp : nullptr);
  if (gs && gs->used && gyro.converged()) SetGSensitivity(run, &gyro, acc);
  gyro.model_notes.push_back(gs ? gs->reason : "gyro g-sensitivity left out: fewer than 10 rests, or rests not spanning "
                                               "three axes, cannot identify it");
  SetAppliedResidual(run, &gyro, acc);
  Keep(run, std::move(gyro));
}

void RunKnownAttitude(Run& run, bool gyro, bool accel) {
  const std::vector<PositionMean> means = run.Means();
  const Method m = run.o.method;
  if (m == Method::kSixPosition && means.size() != 6)
    throw Error(fmt::format("method six-position needs a 6-position session; {} has {} (use known-attitude)",
                            run.Source(), means.size()));
  if (m == Method::kPos24 && means.size() != 24)
    throw Error(fmt::format("method pos24 needs a 24-position session; {} has {} (use known-attitude)", run.Source(),
                            means.size()));
  for (Sensor s : {Sensor::kAccel, Sensor::kGyro}) {
    if (!(s == Sensor::kGyro ? gyro : accel)) continue;
    KnownAttitudeOptions ko;
    ko.sensor = s;
    ko.mean_covariance = run.mean_cov.Of(s);
    ko.pointing_sd_arcsec = run.o.placement_error_deg * 3600.0;
    if (run.o.model == "auto") {
      if (!Keep(run, KnownAttitudeAuto(run, means, &ko).calibration)) return;
      continue;
    }
    if (!run.o.model.empty()) ko.model = ParseKnownAttitudeModel(run.o.model);
    else ko.model = s == Sensor::kAccel ? KnownAttitudeModel::kMisalignment : KnownAttitudeModel::kBiasScale;
    if (!Keep(run, KnownAttitudeCalibrate(means, run.site.site, ko).calibration)) return;
  }
}

void RunNorm(Run& run, bool gyro, bool accel, GyroMethod gm) {
  const std::vector<PositionMean> means = run.Means();
  const NormOptions no = NormOptionsOf(run);
  const Method m = run.o.method;
  if (m == Method::kTiltAided) {
    if (!gyro) return;
    TriadCalibration acc;
    if (!AccelForGyro(run, means, no, &acc)) return;
    if (gm == GyroMethod::kRotationIntegration) return RunRotationIntegration(run, means, no);
    NormOptions og = no;
    if (og.model == NormModel::kM12q) og.model = NormModel::kM9;  // the gyro model stays m6 or m9
    const TriadModel gprior = NormPrior(run, Sensor::kGyro, means);
    if (AutoModel(run)) {
      og.model = NormModel::kM9;
      NormOptions trial = og;
      trial.accept_weak_design = false;
      const DesignAnalysis d = AnalyzeTiltAidedDesign(means, acc, run.site.site, gprior, trial);
      if (d.singular || d.weak) {
        og.model = NormModel::kM6;
        run.left_out.push_back(NormLeftOut(Sensor::kGyro, NormModel::kM9, NormModel::kM6, DesignShortfall(d)));
      }
    }
    Keep(run, TiltAidedGyro(means, acc, run.site.site, gprior, WithCovariance(og, run, Sensor::kGyro)));
    if (run.o.accel_calibration) run.r.accel = acc;
    return;
  }
  for (Sensor s : {Sensor::kAccel, Sensor::kGyro}) {
    if (!(s == Sensor::kGyro ? gyro : accel)) continue;
    if (s == Sensor::kGyro && gm == GyroMethod::kRotationIntegration) return RunRotationIntegration(run, means, no);
    const double R = s == Sensor::kGyro ? run.site.site.earth_rate_radps : run.site.site.gravity_mps2;
    const TriadModel prior = NormPrior(run, s, means);
    const NormOptions ns = WithCovariance(NormOptionsFor(run, s, means, R, prior), run, s);
    TriadCalibration c = m == Method::kNormIterative ? NormIterative(s, means, R, prior, ns) : NormLM(s, means, R, prior, ns);
    if (!Keep(run, std::move(c))) return;
  }
}

// The noise model of the position means (docs/theory.md §15.7): fitted to the
// rests, each term the prior's where the rests do not determine it
// (--position-noise correlated), or as --position-noise says.
void SetPositionNoise(Run& run) {
  const PositionNoise pn = run.o.position_noise;
  if (pn == PositionNoise::kIndependent) return;
  if (pn == PositionNoise::kPrior) {
    run.mean_cov = MeanCovarianceFromSpec(run.Means(), run.spec);
    return;
  }
  RestNoiseOptions no;
  no.use = pn;
  const RestNoiseResult fit = FitRestNoise(run.rec, run.intervals, run.spec, no);
  run.mean_cov = MeanCovarianceFromNoise(run.Means(), fit);
}

// Each triad says where the noise model of its means came from: that model
// when its estimator used it (it then has a bound), else independent positions.
void NameNoiseSource(Run& run) {
  for (auto* c : {&run.r.gyro, &run.r.accel}) {
    if (!*c) continue;
    const Sensor s = (*c)->sensor;
    const bool used = (*c)->bound_sd.size() > 0 && run.mean_cov.Has(s);
    (*c)->noise_source = used ? (s == Sensor::kGyro ? run.mean_cov.gyro_source : run.mean_cov.accel_source)
                              : "independent";
    (*c)->noise_model = used ? (s == Sensor::kGyro ? run.mean_cov.gyro_model : run.mean_cov.accel_model)
                             : "each position its batch-means standard error (docs/theory.md §6.1)";
  }
}

// Each term's sigma against its target (sigma_target.hpp): a miss refuses the
// result, naming the rests too short for their noise and the dwell they need
// (white noise from the rests' own fit, FitRestNoise; the total from what the
// estimator used: the noise model's covariance, or each rest's SEM).
void CheckSigmaTargets(Run& run, bool gyro_by_turns) {
  if (run.r.status != CalibrationStatus::kConverged) return;
  // The targets asked for refuse the result; the defaults (not with
  // --accept-weak-design) only warn: the other terms may still be worth having.
  const TriadCalibration* gc = run.r.gyro ? &*run.r.gyro : nullptr;
  const TriadCalibration* ac = run.r.accel ? &*run.r.accel : nullptr;
  std::optional<SigmaShortfall> miss = FirstShortfall(gc, ac, run.o.max_sigma, gyro_by_turns);
  const bool refuse = miss.has_value();
  if (!miss && !run.o.accept_weak_design) miss = FirstShortfall(gc, ac, SigmaTargets(run.o.max_sigma), gyro_by_turns);
  if (!miss) return;
  const bool g = ToString(miss->target.term)[0] == 'g';
  const Sensor s = g ? Sensor::kGyro : Sensor::kAccel;
  const bool matrix = miss->target.term == SigmaTerm::kGyroMisalignment ||
                      miss->target.term == SigmaTerm::kAccelMisalignment;
  const int i = matrix ? miss->reached.axis / 3 : miss->reached.axis;
  std::optional<RestNoiseResult> fit;
  try {
    fit = FitRestNoise(run.rec, run.intervals, run.spec);
  } catch (const Error&) {  // too few samples to fit: the dwell model takes the noise as white
  }
  const TriadCalibration& c = g ? *run.r.gyro : *run.r.accel;
  const bool cov = c.noise_source != "independent" && !c.noise_source.empty() && run.mean_cov.Has(s);
  std::vector<RestVariance> rests;
  for (std::size_t p = 0; p < run.intervals.size(); ++p) {
    const PositionMean& m = run.intervals[p].mean;
    const double sem = g ? m.gyro_sem(i) : m.accel_sem(i);
    const double n = fit ? fit->Of(s).figures[static_cast<std::size_t>(i)].white_noise_density : 0.0;
    const double dwell = std::max(m.end_s - m.start_s, 1e-9);
    rests.push_back({m.start_s, m.end_s, cov ? run.mean_cov.Of(s)[static_cast<std::size_t>(i)](p, p) : sem * sem,
                     n * n / dwell, m.label});
  }
  ExplainShortfall(&*miss, rests);
  if (!refuse) {
    std::string w = miss->message;
    std::replace(w.begin(), w.end(), '\n', ' ');
    run.r.warnings.push_back(w);
    return;
  }
  run.r.status = CalibrationStatus::kFailedCheck;
  run.r.message = miss->message;
}

// The shared part of both entry points, once the windows are averaged.
CalibrationResult Finish(Run& run) {
  const CalibrateOptions& o = run.o;
  run.r.method = ToString(o.method);
  run.r.site = run.site.site;
  run.r.source = run.Source();
  run.r.status = CalibrationStatus::kConverged;
  run.r.message.clear();
  for (const auto& iv : run.intervals) run.r.positions.push_back(iv.mean.label);
  const SensorChoice sc = o.sensor == SensorChoice::kAuto ? (o.method == Method::kRate ? SensorChoice::kGyro
                                                                                        : SensorChoice::kBoth)
                                                          : o.sensor;
  GyroMethod gm = o.gyro_method;
  if (gm == GyroMethod::kAuto)
    gm = run.detected && o.method != Method::kTiltAided ? GyroMethod::kRotationIntegration : GyroMethod::kMethod;
  const bool gyro = (sc == SensorChoice::kGyro || sc == SensorChoice::kBoth) && gm != GyroMethod::kNone;
  const bool accel = sc == SensorChoice::kAccel || sc == SensorChoice::kBoth;
  if (!run.site.latitude && !run.detected)
    run.r.warnings.push_back("the latitude is not known (no site in the session, no --latitude): it is reported as 0");
  const bool needs_latitude = (gyro && gm == GyroMethod::kMethod &&
                               (o.method == Method::kTiltAided || o.method == Method::kRate || !IsNormMethod(o.method)));
  if (needs_latitude && !run.site.latitude)
    throw UsageError(fmt::format("method {} needs the latitude for the gyros (Earth rate's direction): give --latitude "
                                 "DEG or a site in the session", ToString(o.method)));
  const bool needs_gravity = accel || o.method == Method::kTiltAided ||
                             (gyro && gm == GyroMethod::kRotationIntegration && !o.accel_calibration);
  if (needs_gravity && !run.site.gravity)
    throw UsageError(fmt::format("{} needs the local gravity: {}{}",
                                 run.detected ? "calibrate RECORDING..." : "this session", kGravityAdvice,
                                 run.detected ? "" : ", or a site in the session"));

  if (o.method == Method::kRate) {
    if (!run.session || run.session->rotations.empty())
      throw Error(fmt::format("{}: method rate needs the session's rotations (constant-rate turns about the vertical "
                              "with each axis up); {}", run.Source(),
                              run.session ? "the session lists none" : "give --session FILE"));
    RateTestOptions ro;
    ro.sem_floor_counts = FlickerFloor(run.spec.gyro);
    ro.placement_sd_arcsec = o.placement_error_deg * 3600.0;
    Keep(run, RateTestCalibrate(run.rec, RateRunsFromSession(*run.session), run.site.site, ro).calibration);
    return run.r;
  }
  if (run.intervals.empty())
    throw Error(fmt::format("{}: the session lists no static positions; method {} needs them", run.Source(),
                            ToString(o.method)));
  SetPositionNoise(run);
  if (IsNormMethod(o.method)) RunNorm(run, gyro, accel, gm);
  else {
    for (const auto& iv : run.intervals)
      if (!iv.mean.c_b_n)
        throw UsageError(fmt::format("{}: position \"{}\" has no orientation; method {} needs the commanded "
                                     "orientation of every position (docs/session.md), norm methods do not",
                                     run.Source(), iv.mean.label, ToString(o.method)));
    RunKnownAttitude(run, gyro && gm == GyroMethod::kMethod, accel);
    if (run.r.status == CalibrationStatus::kConverged && gyro && gm == GyroMethod::kRotationIntegration)
      RunRotationIntegration(run, run.Means(), NormOptionsOf(run));
  }
  NameNoiseSource(run);
  CheckSigmaTargets(run, gyro && gm == GyroMethod::kRotationIntegration);
  return run.r;
}

// Ferraris: accelerometers by known attitude on the faces found from the data
// (only the up axis matters to them), gyros by rotation integration with the
// whole turns' headings known.
void RunFerraris(Run& run, const ProcedureRecognition& pr, ProcedureReport* rep) {
  const CalibrateOptions& o = run.o;
  std::vector<PositionMean> faces = run.Means();
  for (std::size_t k = 0; k < faces.size(); ++k)
    faces[k].c_b_n = OrientationFromLetters(AxisUpLetters(pr.faces[k].axis, pr.faces[k].up));
  const bool want_gyro = o.sensor != SensorChoice::kAccel && o.gyro_method != GyroMethod::kNone;
  const bool want_accel = o.sensor != SensorChoice::kGyro;
  TriadCalibration acc;
  if (o.accel_calibration) {
    acc = *o.accel_calibration;
    rep->accel_method = "given (--accel-calibration)";
  } else {
    KnownAttitudeOptions ko;
    ko.sensor = Sensor::kAccel;
    const bool automatic = o.model.empty() || o.model == "auto";
    if (!automatic) ko.model = ParseKnownAttitudeModel(o.model);
    acc = (automatic ? KnownAttitudeAuto(run, faces, &ko) : KnownAttitudeCalibrate(faces, run.site.site, ko)).calibration;
    // Short rests show only their white noise; the bias wander between them is the prior's flicker floor.
    if (acc.model_rejected && !(run.prior[1] && run.spec.accel.bias_instability.maxCoeff() > 0))
      run.r.warnings.push_back(
          "the accelerometer chi2 exceeds its degrees of freedom, and no --prior gives the accelerometers' "
          "bias_instability: a rest of a few seconds shows only its white noise, not the bias wander between rests; "
          "give --prior with the datasheet's noise (white_noise_density, bias_instability) so that each rest's sigma "
          "holds it");
    rep->accel_method = fmt::format("known-attitude, model {}, on the {} faces found from the specific force",
                                    ToString(ko.model), faces.size());
    if (!want_accel) rep->accel_method += " (for the gravity directions only)";
    if (!Keep(run, acc) || !want_gyro) {
      if (!want_accel) run.r.accel.reset();
      return;
    }
    if (!want_accel) run.r.accel.reset();
  }
  if (!want_gyro) return;
  RotationIntegrationOptions ro;
  ro.bias = o.gyro_bias;
  ro.min_transitions = 6;
  ro.turn_heading_sd_deg = o.turn_heading_sd_deg;
  for (const auto& m : pr.motions) ro.whole_turns.push_back(m.whole_turns);
  // g-sensitivity from the faces, used when the bias differs between them more than its noise explains.
  GSensitivityFit gs = GyroGSensitivityFromRests(run.intervals, acc);
  const Eigen::Matrix3d g_counts = gs.g;  // the motions take G as first fitted (the vertical Earth rate is sensed)
  const auto& gp = run.PriorOf(Sensor::kGyro);
  std::optional<TriadCalibration> first;
  if (run.site.latitude) {
    // Judged on the faces less the vertical Earth rate, through a map fitted without G (§9.6).
    first = RotationIntegrationGyro(run.rec, run.intervals, acc, ro, gp ? &*gp : nullptr);
    if (first->converged()) {
      const GSensitivityEarth earth = EarthOf(run, &*first);
      gs = GyroGSensitivityFromRests(run.intervals, acc, &earth);
    }
  }
  if (gs.significant) ro.g_sensitivity_counts = g_counts;
  TriadCalibration gyro = first && !gs.significant
                              ? std::move(*first)
                              : RotationIntegrationGyro(run.rec, run.intervals, acc, ro, gp ? &*gp : nullptr);
  if (gs.significant && gyro.converged()) SetGSensitivity(run, &gyro, acc);
  SetAppliedResidual(run, &gyro, acc);
  Keep(run, std::move(gyro));
  const std::string gsens =
      gs.significant ? fmt::format(", g-sensitive through the motions: g-sensitivity from the faces (chi2 of the rest "
                                   "biases {:.1f} for {} dof without it, {:.1f} for {} with), in the file and applied by "
                                   "`apply`", gs.chi2_without, gs.dof_without, gs.chi2_with, gs.dof_with)
                     : std::string();
  rep->gyro_method = fmt::format("rotation integration ({} bias{}) with {} whole turns of known heading (1-sigma {:g} deg)",
                                 ToString(o.gyro_bias), gsens, pr.whole_turns, o.turn_heading_sd_deg);
  if (!gs.significant)
    rep->left_out.push_back(fmt::format(
        "gyro g-sensitivity: fitting it to the faces' gyro biases does not lower their chi2 significantly ({:.1f} for "
        "{} dof without, {:.1f} for {} with), so it is left out; longer rests on each face would show a smaller one",
        gs.chi2_without, gs.dof_without, gs.chi2_with, gs.dof_with));
  rep->left_out.push_back("accelerometer terms beyond second order (cubic, cross-quadratic): need tilted rests, e.g. "
                          "the multi-pose procedure");
  rep->left_out.insert(rep->left_out.begin(), run.left_out.begin(), run.left_out.end());
}

void ResolvePrior(Run& run, const std::optional<ImuModel>& nominal, const Prior& prior) {
  run.prior[0] = prior.gyro ? prior.gyro : nominal ? std::optional<TriadModel>(nominal->gyro) : std::nullopt;
  run.prior[1] = prior.accel ? prior.accel : nominal ? std::optional<TriadModel>(nominal->accel) : std::nullopt;
  if (run.prior[0]) run.spec.gyro = *run.prior[0];
  if (run.prior[1]) run.spec.accel = *run.prior[1];
}

}  // namespace

const char* ToString(Method m) {
  switch (m) {
    case Method::kNormIterative: return "norm-iterative";
    case Method::kNormLM: return "norm-lm";
    case Method::kTiltAided: return "tilt-aided";
    case Method::kRate: return "rate";
    case Method::kKnownAttitude: return "known-attitude";
    case Method::kSixPosition: return "six-position";
    case Method::kPos24: return "pos24";
    case Method::kSystematic: return "systematic";
  }
  return "?";
}

std::vector<Method> AllMethods() { return {std::begin(kMethods), std::end(kMethods)}; }

Method ParseMethod(const std::string& s) { return enum_words::Parse(s, kMethods, "method", true); }

bool IsNormMethod(Method m) {
  return m == Method::kNormIterative || m == Method::kNormLM || m == Method::kTiltAided;
}

const char* ToString(SensorChoice s) {
  switch (s) {
    case SensorChoice::kAuto: return "auto";
    case SensorChoice::kGyro: return "gyro";
    case SensorChoice::kAccel: return "accel";
    case SensorChoice::kBoth: return "both";
  }
  return "?";
}

SensorChoice ParseSensorChoice(const std::string& s) { return enum_words::Parse(s, kSensorChoices, "sensor"); }

const char* ToString(GyroMethod m) {
  switch (m) {
    case GyroMethod::kAuto: return "auto";
    case GyroMethod::kMethod: return "method";
    case GyroMethod::kRotationIntegration: return "rotation-integration";
    case GyroMethod::kNone: return "none";
  }
  return "?";
}

GyroMethod ParseGyroMethod(const std::string& s) { return enum_words::Parse(s, kGyroMethods, "gyro method"); }

Prior LoadPrior(const std::string& file) { return PriorFromJsonText(ReadFile(file), file); }

Prior PriorFromJsonText(const std::string& text, const std::string& file) {
  const ImuModel m = ImuModelFromJsonText(text, file);  // validates, names file and field
  const nlohmann::json j = nlohmann::json::parse(text);
  Prior p;
  p.source = file;
  if (j.contains("gyro")) p.gyro = m.gyro;
  if (j.contains("accel")) p.accel = m.accel;
  return p;
}

std::string CalibrateOptions::Validate() const {
  if (!(trim_s >= 0) || !std::isfinite(trim_s))
    return fmt::format("invalid option: trim = {} (s); expected >= 0", trim_s);
  if (max_iterations < 0)
    return fmt::format("invalid option: max_iterations = {} (1); expected >= 0 (0 = the method's default)",
                       max_iterations);
  if (gravity_mps2 && !(*gravity_mps2 > 0 && std::isfinite(*gravity_mps2)))
    return fmt::format("invalid option: gravity = {} (m/s^2); expected > 0", *gravity_mps2);
  if (latitude_deg && !(std::abs(*latitude_deg) <= 90))
    return fmt::format("invalid option: latitude = {} (deg); expected -90 to 90", *latitude_deg);
  if (height_m && !std::isfinite(*height_m)) return fmt::format("invalid option: height = {} (m); expected finite", *height_m);
  if (height_m && !latitude_deg) return "invalid option: --height needs --latitude (normal gravity at that site)";
  try {
    if (model == "auto") {
      if (method == Method::kRate)
        return "method rate has no --model (it fits scale factor, cross-coupling and bias); drop --model auto";
    } else if (IsNormMethod(method) && !model.empty()) {
      const NormModel m = ParseNormModel(model);
      if (method == Method::kNormIterative && m != NormModel::kM6)
        return "method norm-iterative fits the paper's model m6 only; use norm-lm for m9 or m12q";
    } else if (method == Method::kRate && !model.empty()) {
      return fmt::format("method rate has no --model (it fits scale factor, cross-coupling and bias); drop --model {}",
                         model);
    } else if (!model.empty()) {
      ParseKnownAttitudeModel(model);
    }
  } catch (const UsageError& e) {
    return e.what();
  }
  if (method == Method::kRate && (sensor == SensorChoice::kAccel || sensor == SensorChoice::kBoth))
    return "method rate calibrates gyros only; use --sensor gyro, or pos24/known-attitude for accelerometers";
  if (method == Method::kTiltAided && sensor == SensorChoice::kAccel)
    return "method tilt-aided calibrates gyros (with the accelerometers first); use --sensor gyro or both";
  if (gyro_method == GyroMethod::kNone && sensor == SensorChoice::kGyro)
    return "--sensor gyro with --gyro-method none leaves nothing to calibrate";
  if (gyro_method == GyroMethod::kRotationIntegration && method == Method::kRate)
    return "method rate calibrates the gyros itself; drop --gyro-method rotation-integration";
  if (accel_calibration && accel_calibration->sensor != Sensor::kAccel)
    return "invalid option: accel_calibration holds a gyro calibration; expected the accelerometers'";
  if (const std::string e = detector.Validate(); !e.empty()) return e;
  if (!(turn_heading_sd_deg > 0) || !std::isfinite(turn_heading_sd_deg))
    return fmt::format("invalid option: turn_heading_sd = {} (deg); expected > 0", turn_heading_sd_deg);
  if (!(placement_error_deg >= 0 && placement_error_deg <= 30))
    return fmt::format("invalid option: placement_error = {} (deg); expected 0 to 30", placement_error_deg);
  if (method == Method::kSystematic) {
    if (const std::string e = systematic.Validate(); !e.empty()) return e;
    if (sensor == SensorChoice::kGyro || sensor == SensorChoice::kAccel)
      return "method systematic calibrates both triads together (each sees the other's errors); drop --sensor";
    if (!model.empty())
      return "method systematic has no --model (it estimates bias, scale factor and misalignment of both triads; "
             "--second-order adds the accelerometer second-order terms); drop --model " + model;
    if (procedure)
      return "method systematic takes the rests of a recording from static detection; drop --procedure";
  }
  return ValidateSigmaTargets(max_sigma);
}

namespace {
CalibrationResult CalibrateSystematic(const Session* session, const Recording& rec, const CalibrateOptions& o,
                                      const Prior& prior);
}  // namespace

CalibrationResult Calibrate(const Session& session, const Recording& recording, const CalibrateOptions& options,
                            const Prior& prior) {
  if (const std::string e = options.Validate(); !e.empty()) throw UsageError(e);
  if (options.method == Method::kSystematic) return CalibrateSystematic(&session, recording, options, prior);
  CheckRecording(recording);
  Session resolved = session;  // sample windows as times, for every method alike
  ResolveWindows(&resolved, recording);
  CheckSessionWindows(resolved, recording);
  Run run{recording, &resolved, {}, ResolveSite(session.site, options), options, {}, {}, false, {}, {}, {}};
  ResolvePrior(run, session.nominal, prior);
  if (options.method != Method::kRate)
  {
    run.intervals = AverageSessionWindows(recording, resolved, options.trim_s, 20, &run.spec);
    CheckWindowsStatic(resolved, recording, options.trim_s);
  }
  return Finish(run);
}

namespace {
// A run on rests still to be detected: the recording checked, the site's
// gravity required (the detector's reference), the prior resolved.
Run DetectedRun(const Recording& recording, const CalibrateOptions& options, const Prior& prior) {
  CheckRecording(recording);
  Run run{recording, nullptr, {}, ResolveSite(std::nullopt, options), options, {}, {}, true, {}, {}, {}};
  if (!run.site.gravity) throw UsageError(fmt::format("calibrate RECORDING... needs the local gravity: {}", kGravityAdvice));
  ResolvePrior(run, std::nullopt, prior);
  return run;
}

// A recording without a session and without a procedure: its rests detected
// with a long first rest; --model auto's omissions go to *left_out.
CalibrationResult CalibrateDetected(const Recording& recording, const CalibrateOptions& options, const Prior& prior,
                                    std::vector<std::string>* left_out) {
  if (!IsNormMethod(options.method))
    throw UsageError(fmt::format("method {} needs the commanded attitudes of a session; on a recording without one, "
                                 "use a norm method (norm-lm, norm-iterative, tilt-aided), or give --session FILE with "
                                 "orientations (docs/session.md)", ToString(options.method)));
  Run run = DetectedRun(recording, options, prior);
  StaticDetectorOptions det = options.detector;
  det.reference = run.site.site.gravity_mps2;
  if (options.model == "m6") det.criterion_model = "m6";  // the m9 criterion would refuse what m6 can use
  try {
    run.intervals = DetectStatic(recording, det).intervals;
  } catch (const Error&) {
    // --model auto: axis-aligned faces leave the m9 criterion weak; choose the threshold by m6.
    if (!AutoModel(run) || det.criterion_model != "m9") throw;
    det.criterion_model = "m6";
    run.intervals = DetectStatic(recording, det).intervals;
  }
  if (prior.gyro || prior.accel) AddFlickerFloor(&run.intervals, run.spec);
  CalibrationResult r = Finish(run);
  *left_out = run.left_out;
  return r;
}
}  // namespace

namespace {
// Method systematic (systematic.hpp): both triads at once by the navigation
// filter, on the session's static windows or, without a session, on the
// rests that static detection finds (no long first rest needed: the filter
// aligns at the first rest of min_align_s).
CalibrationResult CalibrateSystematic(const Session* session, const Recording& rec, const CalibrateOptions& o,
                                      const Prior& prior) {
  CheckRecording(rec);
  Run run{rec, session, {}, ResolveSite(session ? session->site : std::nullopt, o), o, {}, {}, session == nullptr,
          {}, {}, {}};
  if (!run.site.latitude)
    throw UsageError(fmt::format("method systematic navigates at the site and needs its latitude (the Earth rate's "
                                 "direction, normal gravity): give --latitude DEG [--height M] [--gravity G]{}",
                                 session ? ", or a site in the session" : ""));
  ResolvePrior(run, session ? session->nominal : std::nullopt, prior);
  if (!run.prior[0] || !run.prior[1])
    throw UsageError(fmt::format("method systematic starts from the factory values and the noise figures "
                                 "(white_noise_density, bias_instability) of both triads; {} has no {}: give --prior "
                                 "FILE with \"gyro\" and \"accel\"{}",
                                 run.Source().empty() ? "the input" : run.Source(),
                                 !run.prior[0] && !run.prior[1] ? "prior" : !run.prior[0] ? "gyro prior" : "accelerometer prior",
                                 session ? ", or nominal values in the session" : ""));
  ImuModel pm;
  pm.gyro = *run.prior[0];
  pm.accel = *run.prior[1];
  std::vector<RestWindow> rests;
  if (session) {
    Session resolved = *session;
    ResolveWindows(&resolved, rec);
    CheckSessionWindows(resolved, rec);
    rests = RestsFromSession(resolved, rec, o.systematic.samples);
  } else {
    StaticDetectorOptions det = o.detector;
    det.reference = run.site.site.gravity_mps2;
    det.init_s = 0;
    det.criterion_model = "stable";  // the rests' scale (rates or increments) need not fit a norm
    // The strictest threshold given: motion inside a rest corrupts the filter's
    // zero-velocity updates, while a shorter rest only gives fewer of them.
    if (!det.multipliers.empty()) det.multipliers = {*std::min_element(det.multipliers.begin(), det.multipliers.end())};
    det.min_intervals = std::min<std::size_t>(det.min_intervals, 3);
    rests = RestsFromIntervals(DetectStatic(rec, det).intervals);
  }
  const SystematicResult sr = SystematicCalibrate(rec, rests, run.site.site, pm, o.systematic);
  CalibrationResult r = sr.ToCalibrationResult(run.site.site, run.Source());
  for (const auto& rest : sr.rests) r.positions.push_back(rest.label);
  r.status = sr.converged ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
  r.message = sr.converged ? "" : fmt::format("systematic: no convergence after {} passes ({}); --max-passes allows "
                                              "more", sr.passes, sr.termination);
  if (sr.model_rejected)
    r.warnings.push_back(fmt::format(
        "the zero-velocity innovations reject the noise model: chi2 {:.1f} for {} dof (p = {:.2g}); the prior's noise "
        "figures are too small for this IMU, or a term the filter does not estimate is present{}",
        sr.chi2, sr.dof, sr.chi2_p_value,
        !o.systematic.second_order && !o.systematic.lever_arms
            ? " (accelerometer second order: --second-order; the inner lever arms: --lever-arms)"
        : !o.systematic.second_order ? " (accelerometer second order: --second-order)"
        : !o.systematic.lever_arms   ? " (the inner lever arms: --lever-arms)"
                                     : ""));
  return r;
}
}  // namespace

// A recording calibrated by procedure (options.procedure): detection without
// a long first rest, recognition, then the procedure's methods.
CalibrationResult CalibrateByProcedure(const Recording& recording, const CalibrateOptions& options, const Prior& prior) {
  Run run = DetectedRun(recording, options, prior);
  StaticDetectorOptions det = options.detector;
  det.reference = run.site.site.gravity_mps2;
  det.init_s = 0;
  det.criterion_model = "m6";
  det.min_intervals = std::min<std::size_t>(det.min_intervals, 6);
  StaticDetection found;
  try {
    found = DetectStatic(recording, det);
  } catch (const Error&) {
    det.criterion_model = "stable";  // six rests leave a norm fit no degrees of freedom
    found = DetectStatic(recording, det);
  }
  run.intervals = TrimToGyroRest(recording, found.intervals);
  if (prior.gyro || prior.accel) AddFlickerFloor(&run.intervals, run.spec);

  ProcedureRecognitionOptions po;
  if (run.prior[0]) {
    const TriadModel& g = *run.prior[0];
    po.gyro_scale = (Eigen::Matrix3d::Identity() + g.misalignment).inverse() * g.scale_factor.cwiseInverse().asDiagonal();
  } else if (options.gyro_in_radps) {
    po.gyro_scale = Eigen::Matrix3d::Identity();
  }
  if (run.prior[1]) po.accel_prior = *run.prior[1];
  const ProcedureRecognition pr = RecognizeProcedure(recording, run.intervals, po);
  ProcedureReport rep;
  rep.recognized = *options.procedure == RecordedProcedure::kAuto;
  RecordedProcedure p = *options.procedure;
  if (rep.recognized) {
    if (pr.procedure == RecordedProcedure::kAuto)
      throw Error(fmt::format("{}: the procedure was not recognised: {}; name it with --procedure, or give --session "
                              "FILE", recording.source.empty() ? "the recording" : recording.source, pr.reason));
    p = pr.procedure;
    rep.reason = pr.reason;
  } else {
    rep.reason = fmt::format("named with --procedure; detection found: {}", pr.reason);
  }
  rep.name = ToString(p);
  if (const std::string bad = CheckProcedure(pr, p); !bad.empty())
    throw Error(recording.source.empty() ? bad : fmt::format("{}: {}", recording.source, bad));

  if (p == RecordedProcedure::kMultiPose) {
    CalibrateOptions o2 = options;
    o2.procedure.reset();
    CalibrationResult r;
    std::vector<std::string> left_out;
    try {
      r = CalibrateDetected(recording, o2, prior, &left_out);
    } catch (const Error&) {
      // Today's detection needs a long first rest: keep the procedure's rests.
      run.r.method = ToString(options.method);
      run.left_out.clear();
      r = Finish(run);
      left_out = run.left_out;
    }
    rep.left_out = left_out;
    rep.accel_method = r.accel ? r.accel->model + " norm (" + r.method + ") on the detected rests" : "";
    rep.gyro_method = r.gyro ? std::string("rotation integration (") + ToString(options.gyro_bias) + " bias" +
                                   (r.gyro->g_sensitivity ? ", g-sensitivity from the rests" : "") + ")"
                             : "";
    if (r.gyro)
      for (const std::string& n : r.gyro->model_notes)
        if (n.find("left out") != std::string::npos) rep.left_out.push_back(n);
    r.procedure = rep;
    return r;
  }
  if (p == RecordedProcedure::kSixRest) {
    // Long quiet rests: the session path (gyros by the method itself), on the
    // whole still spans less --trim, as a session's windows.
    run.intervals = TrimToGyroRest(recording, WidenToStillSpan(recording, found.intervals, det, options.trim_s));
    if (prior.gyro || prior.accel) AddFlickerFloor(&run.intervals, run.spec);
    run.detected = false;
    CalibrationResult r = Finish(run);
    rep.left_out = run.left_out;
    rep.accel_method = r.accel ? r.accel->model + " " + r.method : "";
    rep.gyro_method = r.gyro ? r.gyro->model + " " + r.method + " (Earth rate)" : "";
    r.procedure = rep;
    return r;
  }
  // Ferraris.
  run.r.method = "ferraris";
  run.r.site = run.site.site;
  run.r.source = run.Source();
  run.r.status = CalibrationStatus::kConverged;
  run.r.message.clear();
  for (const auto& iv : run.intervals) run.r.positions.push_back(iv.mean.label);
  RunFerraris(run, pr, &rep);
  CheckSigmaTargets(run, true);
  run.r.procedure = rep;
  return run.r;
}

CalibrationResult Calibrate(const Recording& recording, const CalibrateOptions& options, const Prior& prior) {
  if (const std::string e = options.Validate(); !e.empty()) throw UsageError(e);
  if (options.method == Method::kSystematic) return CalibrateSystematic(nullptr, recording, options, prior);
  if (options.procedure) return CalibrateByProcedure(recording, options, prior);
  std::vector<std::string> left_out;
  CalibrationResult r = CalibrateDetected(recording, options, prior, &left_out);
  for (const auto& l : left_out) r.warnings.push_back("--model auto left out " + l);
  return r;
}

namespace {
// strapcal's imu.csv of increments names its columns dtheta_x..dv_z (simulate
// --output increments): method systematic on increments reads those by
// default (by header name; --columns maps others).
ReaderOptions ForSamples(ReaderOptions r, const CalibrateOptions& o) {
  if (o.method != Method::kSystematic || o.systematic.samples != SampleOutput::kIncrements) return r;
  constexpr const char* kIncrementNames[] = {"dtheta_x", "dtheta_y", "dtheta_z", "dv_x", "dv_y", "dv_z"};
  for (std::size_t c = 1; c < 7; ++c)
    if (r.columns[c].empty() || r.columns[c] == kChannelNames[c]) r.columns[c] = kIncrementNames[c - 1];
  return r;
}
}  // namespace

CalibrationResult CalibrateSession(const std::string& session_path, const CalibrateOptions& options,
                                   const Prior& prior, const std::optional<ReaderOptions>& reader) {
  if (const std::string e = options.Validate(); !e.empty()) throw UsageError(e);
  const Session session = LoadSession(session_path);
  Recording rec;
  ReadReport rep;
  try {
    rec = ReadRecording(SessionRecordingFiles(session_path, session),
                        reader ? *reader : ForSamples(SessionReaderOptions(session), options), &rep);
  } catch (const Error& e) {
    // strapcal's imu.csv of increments read as rates, or of rates read as
    // increments: say how to read it. The header the reader found is quoted
    // after `found "` (reader.cpp's missing-column error).
    const std::string m = e.what();
    const std::size_t found = m.find("expected a column \"");
    const std::size_t header = found == std::string::npos ? found : m.find("found \"", found);
    if (options.method != Method::kSystematic || header == std::string::npos) throw;
    const std::string names = m.substr(header);
    const bool rates = options.systematic.samples == SampleOutput::kRates;
    if (rates && names.find("dtheta_x") != std::string::npos)
      throw Error(m + "; or, for these increments (dtheta_x..dv_z), give --samples increments", e.code());
    if (!rates && names.find("dtheta_x") == std::string::npos && names.find("gx") != std::string::npos)
      throw Error(m + "; or, for these rates (gx..az), drop --samples increments", e.code());
    throw;
  }
  CalibrationResult r = Calibrate(session, rec, options, prior);
  r.source = session_path;
  if (rep.skipped) r.warnings.push_back(rep.Summary());  // --skip-bad-lines: never silently
  return r;
}

bool IsSessionInput(const std::vector<std::string>& in) {
  if (in.size() != 1) return false;
  const std::filesystem::path p(in[0]);
  return IsDirectory(in[0]) || p.extension() == ".json";
}

CalibrationResult CalibrateInput(const std::vector<std::string>& input, const std::string& session_file,
                                 const CalibrateOptions& options, const Prior& prior, const ReaderOverride& reader) {
  if (const std::string e = options.Validate(); !e.empty()) throw UsageError(e);
  if (input.empty() || input.size() > 2)
    throw UsageError(fmt::format("{} inputs; expected a session directory or session.json, or one or two recording "
                                 "files (a table, or the imu_tk pair: accel file, gyro file)", input.size()));
  for (const auto& in : input)
    if (!std::filesystem::exists(in))
      throw Error(in + ": cannot open the file: No such file or directory (expected a session directory or a recording file)");
  if (!session_file.empty() && IsSessionInput(input) && IsDirectory(input[0]))
    throw UsageError("--session FILE goes with recording files; " + input[0] +
                     " is a session directory (calibrate it without --session)");
  auto resolve = [&](const ReaderOptions& base) { return reader ? reader(base) : base; };
  if (!session_file.empty()) {  // recording files and the user's session
    const Session s = LoadSession(session_file);
    CheckSessionNamesRecording(session_file, s, input);
    ReaderOptions base;  // the session's units are honoured; reader flags replace them
    base.time_unit = s.time_unit;
    base.gyro_unit = s.gyro_unit;
    base.accel_unit = s.accel_unit;
    if (s.time_unit == TimeUnit::kSamples) base.rate_hz = s.sample_rate_hz;
    ReadReport rep;
    const Recording rec = ReadRecording(input, resolve(ForSamples(base, options)), &rep);
    CalibrationResult r = Calibrate(s, rec, options, prior);
    if (rep.skipped) r.warnings.push_back(rep.Summary());
    return r;
  }
  if (IsSessionInput(input)) {  // a session with its own recording
    std::optional<ReaderOptions> ro;
    if (reader) ro = reader(ForSamples(SessionReaderOptions(LoadSession(input[0])), options));
    return CalibrateSession(input[0], options, prior, ro);
  }
  ReadReport rep;
  const Recording rec = ReadRecording(input, resolve(ForSamples(ReaderOptions{}, options)), &rep);
  CalibrationResult r = Calibrate(rec, options, prior);
  if (rep.skipped) r.warnings.push_back(rep.Summary());
  return r;
}

}  // namespace strapcal
