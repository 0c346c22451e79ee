#include "strapcal/rate_table.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "strapcal/error.hpp"
#include "strapcal/recording.hpp"
#include "strapcal/units.hpp"
#include "strapcal/statistics.hpp"

namespace strapcal {
namespace {

constexpr const char* kAxisName[3] = {"x", "y", "z"};

// The start attitude of a run: the rate test needs it (the up axis, the Earth-rate input).
const Eigen::Matrix3d& StartAttitude(const SessionRotation& r) {
  if (!r.c_b_n_start)
    throw Error(fmt::format("rate test: run \"{}\" has no start attitude (\"start_orientation\" in the session); the rate "
                            "test needs the attitude each run starts from", r.label));
  return *r.c_b_n_start;
}

// Rotation axis of a run in ENU (unit).
Eigen::Vector3d AxisInNav(const SessionRotation& r) {
  const double n = r.axis.norm();
  if (!(n > 0.0) || !std::isfinite(n))
    throw Error(fmt::format("rate test: run \"{}\": rotation axis [{}, {}, {}] is not a direction", r.label,
                            r.axis.x(), r.axis.y(), r.axis.z()));
  const Eigen::Vector3d a = r.axis / n;
  if (r.frame == "nav") return a;
  if (r.frame == "body") return StartAttitude(r) * a;
  throw Error(fmt::format("rate test: run \"{}\": unknown rotation frame \"{}\"; expected \"nav\" or \"body\"",
                          r.label, r.frame));
}

struct RunData {
  RateRunSummary s;
  Eigen::Vector3d axis_n;
};

RunData ReduceRun(const Recording& rec, const SessionRotation& run, const Site& site,
                  const RateTestOptions& o, std::vector<std::string>& warnings) {
  using units::kDeg;
  RunData d;
  d.s.label = run.label;
  d.axis_n = AxisInNav(run);
  const double rate = run.rate_radps;
  if (!std::isfinite(rate) || rate == 0.0)
    throw Error(fmt::format("rate test: run \"{}\": rate_radps = {} (rad/s); expected a non-zero rate",
                            run.label, rate));
  const double window = run.end_s - run.start_s;
  if (!(window > 0.0))
    throw Error(fmt::format("rate test: run \"{}\": constant-rate window [{}, {}] (s) is empty", run.label,
                            run.start_s, run.end_s));
  const double period = 2.0 * std::numbers::pi / std::fabs(rate);
  const double available = window / period;
  const double n_turns = std::floor(available + 1e-9);
  if (n_turns < 1.0)
    throw Error(fmt::format(
        "rate test: run \"{}\": the constant-rate window of {:.3f} s at {:.4g} deg/s holds {:.3f} turn; "
        "need at least one whole turn ({:.3f} s)",
        run.label, window, rate / kDeg, available, period));

  // Samples of the window, and the nominal sample interval.
  const std::size_t ia = rec.LowerIndex(run.start_s), ib = rec.LowerIndex(run.end_s);
  if (ib < ia + 2 || rec.gyro.size() < ib)
    throw Error(fmt::format("rate test: run \"{}\": the recording has {} samples in [{}, {}] (s)", run.label,
                            ib > ia ? ib - ia : 0, run.start_s, run.end_s));
  const double dt = (rec.t[ib - 1] - rec.t[ia]) / static_cast<double>(ib - 1 - ia);
  const double span = n_turns * period;
  std::size_t m = static_cast<std::size_t>(std::llround(span / dt));
  m = std::min(m, ib - ia);
  const double t0 = run.start_s + 0.5 * (window - span);
  std::size_t i0 = std::max(rec.LowerIndex(t0), ia);
  if (i0 + m > ib) i0 = ib - m;
  if (m < o.min_samples)
    throw Error(fmt::format("rate test: run \"{}\": {} samples in {} whole turn(s); need at least {}", run.label,
                            m, n_turns, o.min_samples));

  d.s.whole_turns = n_turns;
  d.s.n_samples = m;
  d.s.span_start_s = rec.t[i0];
  d.s.span_end_s = rec.t[i0] + static_cast<double>(m) * dt;

  // Mean, and the SEM of the residual after removing the once-per-turn term.
  const double w = std::fabs(rate);
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Matrix3d aty = Eigen::Matrix3d::Zero();  // column j: axis j
  for (std::size_t k = i0; k < i0 + m; ++k) {
    const double th = w * (rec.t[k] - rec.t[i0]);
    const Eigen::Vector3d a(1.0, std::cos(th), std::sin(th));
    ata += a * a.transpose();
    aty += a * rec.gyro[k].transpose();
  }
  const Eigen::Matrix3d coef = ata.ldlt().solve(aty);
  std::vector<double> resid(m);
  for (int j = 0; j < 3; ++j) {
    double sum = 0.0;
    for (std::size_t k = i0; k < i0 + m; ++k) {
      const double th = w * (rec.t[k] - rec.t[i0]);
      const double y = rec.gyro[k](j);
      if (!std::isfinite(y))
        throw Error(fmt::format("rate test: run \"{}\": gyro {} output at t = {} s is not finite", run.label,
                                kAxisName[j], rec.t[k]));
      sum += y;
      resid[k - i0] = y - coef(0, j) - coef(1, j) * std::cos(th) - coef(2, j) * std::sin(th);
    }
    d.s.mean_output(j) = sum / static_cast<double>(m);
    d.s.sem(j) = std::hypot(BatchMeans(resid, o.batches).sem, o.sem_floor_counts(j));
  }

  // Up axis and whole-turn mean input ū = C0ᵀ a (rate + aᵀ ω_ie).
  const Eigen::Vector3d v = StartAttitude(run).transpose() * d.axis_n;
  Eigen::Index i = 0;
  v.cwiseAbs().maxCoeff(&i);
  if (std::fabs(v(i)) < std::cos(o.up_axis_tolerance_deg * kDeg))
    throw Error(fmt::format(
        "rate test: run \"{}\": no body axis within {} deg of the rotation axis (closest: {} at {:.2f} deg)",
        run.label, o.up_axis_tolerance_deg, kAxisName[i], std::acos(std::min(1.0, std::fabs(v(i)))) / kDeg));
  d.s.up_axis = static_cast<int>(i);
  d.s.up_sign = v(i) > 0 ? 1.0 : -1.0;
  d.s.mean_input = v * (rate + d.axis_n.dot(site.EarthRateEnu()));
  const double off_vertical = std::acos(std::min(1.0, std::fabs(d.axis_n.z()))) / kDeg;
  if (off_vertical > o.vertical_tolerance_deg)
    warnings.push_back(fmt::format("run \"{}\": rotation axis is {:.2f} deg from the vertical", run.label,
                                   off_vertical));
  return d;
}

}  // namespace

std::string RateTestOptions::Validate() const {
  if (batches < 2) return fmt::format("invalid option: batches = {} (1); expected >= 2", batches);
  if (!(up_axis_tolerance_deg > 0.0 && up_axis_tolerance_deg < 45.0))
    return fmt::format("invalid option: up_axis_tolerance_deg = {} (deg); expected in (0, 45)",
                       up_axis_tolerance_deg);
  if (!(vertical_tolerance_deg > 0.0))
    return fmt::format("invalid option: vertical_tolerance_deg = {} (deg); expected > 0", vertical_tolerance_deg);
  if (min_samples < 2) return fmt::format("invalid option: min_samples = {} (1); expected >= 2", min_samples);
  if (!(placement_sd_arcsec >= 0.0) || !std::isfinite(placement_sd_arcsec))
    return fmt::format("invalid option: placement_sd_arcsec = {} (arcsec); expected >= 0", placement_sd_arcsec);
  return "";
}

std::string RateTestResult::BriefReport() const {
  double rms = 0.0;
  double tmin = 1e300, tmax = 0.0;
  for (const auto& r : runs) {
    const Eigen::Vector3d u = r.residual.cwiseQuotient(calibration.scale_factor);
    rms += u.squaredNorm();
    tmin = std::min(tmin, r.whole_turns);
    tmax = std::max(tmax, r.whole_turns);
  }
  rms = runs.empty() ? 0.0 : std::sqrt(rms / (3.0 * static_cast<double>(runs.size())));
  return fmt::format("rate: {} runs, {:g}-{:g} whole turns, rms residual {:.3g} deg/h, chi2 {:.3g}/{} (p {:.3g}){}",
                     runs.size(), tmin, tmax, units::RadpsToDegph(rms), calibration.chi2, calibration.dof,
                     calibration.chi2_p_value, calibration.model_rejected ? ", MODEL REJECTED" : "");
}

RateTestResult RateTestCalibrate(const Recording& rec, const std::vector<SessionRotation>& runs, const Site& site,
                                 const RateTestOptions& options) {
  if (const std::string bad = options.Validate(); !bad.empty()) throw UsageError(bad);
  if (rec.gyro.size() != rec.t.size())
    throw Error(fmt::format("rate test: recording has {} times but {} gyro samples", rec.t.size(),
                            rec.gyro.size()));
  RateTestResult res;
  TriadCalibration& cal = res.calibration;
  cal.sensor = Sensor::kGyro;
  cal.model = "rate";

  std::vector<RunData> data;
  for (const auto& r : runs) data.push_back(ReduceRun(rec, r, site, options, cal.warnings));

  // Group by up axis.
  std::vector<int> group[3];
  for (int k = 0; k < static_cast<int>(data.size()); ++k) group[data[k].s.up_axis].push_back(k);
  for (int i = 0; i < 3; ++i) {
    if (group[i].empty())
      throw Error(fmt::format(
          "rate test: no run with the body {} axis along the rotation axis ({} x, {} y, {} z runs); "
          "the rate test needs runs at +w and -w with each body axis up in turn",
          kAxisName[i], group[0].size(), group[1].size(), group[2].size()));
    double lo = 1e300, hi = -1e300;
    std::string labels;
    for (int k : group[i]) {
      lo = std::min(lo, data[k].s.mean_input(i));
      hi = std::max(hi, data[k].s.mean_input(i));
      labels += (labels.empty() ? "\"" : ", \"") + data[k].s.label + "\"";
    }
    if (!(hi - lo > 1e-3 * std::max(std::fabs(hi), std::fabs(lo))))
      throw Error(fmt::format(
          "rate test: the runs with the body {} axis up ({}) all have the same rate; need runs at +w and -w",
          kAxisName[i], labels));
  }

  // Per group i and axis j: N̄_j − Σ_{k≠i} K_jk ū_k = c_j + K_ji ū_i (weighted LS),
  // iterated so that small off-axis inputs use the other groups' K.
  Eigen::Matrix3d K = Eigen::Matrix3d::Zero(), c = Eigen::Matrix3d::Zero();  // c(j, i)
  Eigen::Matrix3d var_K = Eigen::Matrix3d::Zero(), var_c = Eigen::Matrix3d::Zero(),
                  cov_cK = Eigen::Matrix3d::Zero();
  bool unweighted = false;
  for (int iter = 0; iter < 3; ++iter) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        Eigen::Matrix2d ata = Eigen::Matrix2d::Zero(), ata1 = Eigen::Matrix2d::Zero();
        Eigen::Vector2d aty = Eigen::Vector2d::Zero();
        bool all_sem = true;
        for (int k : group[i]) all_sem = all_sem && data[k].s.sem(j) > 0.0;
        unweighted = unweighted || !all_sem;
        for (int k : group[i]) {
          const auto& s = data[k].s;
          double y = s.mean_output(j);
          for (int l = 0; l < 3; ++l)
            if (l != i) y -= K(j, l) * s.mean_input(l);
          const Eigen::Vector2d a(1.0, s.mean_input(i));
          const double wgt = all_sem ? 1.0 / (s.sem(j) * s.sem(j)) : 1.0;
          ata += wgt * a * a.transpose();
          ata1 += a * a.transpose();
          aty += wgt * a * y;
        }
        const Eigen::Vector2d p = ata.ldlt().solve(aty);
        c(j, i) = p(0);
        K(j, i) = p(1);
        Eigen::Matrix2d cov = ata.inverse();
        if (!all_sem) {  // scatter-based, 0 when exactly determined
          double rss = 0.0;
          for (int k : group[i]) {
            const auto& s = data[k].s;
            double y = s.mean_output(j);
            for (int l = 0; l < 3; ++l)
              if (l != i) y -= K(j, l) * s.mean_input(l);
            rss += std::pow(y - p(0) - p(1) * s.mean_input(i), 2);
          }
          const int n = static_cast<int>(group[i].size());
          cov = ata1.inverse() * (n > 2 ? rss / (n - 2) : 0.0);
        }
        var_c(j, i) = cov(0, 0);
        var_K(j, i) = cov(1, 1);
        cov_cK(j, i) = cov(0, 1);
      }
    }
  }
  if (unweighted)
    cal.warnings.push_back("some run means have no noise estimate (zero scatter); their fits are unweighted");

  // A known placement error: the tilt of up axis i is shared by its +w and −w
  // runs, so it moves the slope K_ji by K_jj δ (docs/rate_table.md).
  if (options.placement_sd_arcsec > 0.0) {
    const double s = options.placement_sd_arcsec * units::kArcsec;
    for (int j = 0; j < 3; ++j)
      for (int i = 0; i < 3; ++i)
        if (i != j) var_K(j, i) += K(j, j) * K(j, j) * s * s;
  }
  const Eigen::Vector3d B = c.rowwise().mean();
  res.coupling = K;
  res.coupling_sd = var_K.cwiseSqrt();
  cal.bias = B;
  cal.scale_factor = K.diagonal();
  cal.scale_factor_sd = var_K.diagonal().cwiseSqrt();
  cal.bias_sd = (var_c.rowwise().sum() / 9.0).cwiseSqrt();
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero(), E_sd = Eigen::Matrix3d::Zero();
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) {
      if (i == j) continue;
      E(j, i) = K(j, i) / K(j, j);
      E_sd(j, i) = std::sqrt(var_K(j, i) + E(j, i) * E(j, i) * var_K(j, j)) / std::fabs(K(j, j));
    }
  cal.misalignment = E;
  cal.misalignment_sd = E_sd;

  // Parameters: bias_x..z, then K_ji row-major (counts, counts per rad/s).
  cal.parameter_names = {"bias_x", "bias_y", "bias_z"};
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 3; ++i) cal.parameter_names.push_back(std::string("K_") + kAxisName[j] + kAxisName[i]);
  cal.covariance = Eigen::MatrixXd::Zero(12, 12);
  for (int j = 0; j < 3; ++j) {
    cal.covariance(j, j) = cal.bias_sd(j) * cal.bias_sd(j);
    for (int i = 0; i < 3; ++i) {
      const int q = 3 + 3 * j + i;
      cal.covariance(q, q) = var_K(j, i);
      cal.covariance(j, q) = cal.covariance(q, j) = cov_cK(j, i) / 3.0;
    }
  }

  // Residuals and model check.
  const Eigen::Matrix3d Kinv = K.inverse();
  double chi2 = 0.0;
  int n_obs = 0;
  for (auto& d : data) {
    auto& s = d.s;
    s.residual = s.mean_output - (B + K * s.mean_input);
    for (int j = 0; j < 3; ++j)
      if (s.sem(j) > 0.0) {
        chi2 += std::pow(s.residual(j) / s.sem(j), 2);
        ++n_obs;
      }
    const Eigen::Vector3d u_hat = Kinv * (s.mean_output - B);
    PositionResidual pr;
    pr.label = s.label;
    pr.norm_before = 0.0;
    pr.norm_after = u_hat.norm() - s.mean_input.norm();
    pr.extra = (u_hat - s.mean_input).norm();
    pr.sigma = s.sem.cwiseQuotient(cal.scale_factor).norm();
    cal.residuals.push_back(pr);
    res.runs.push_back(s);
  }
  cal.chi2 = chi2;
  cal.dof = n_obs - 12;
  cal.chi2_p_value = Chi2PValue(chi2, cal.dof);
  cal.model_rejected = cal.dof > 0 && cal.chi2_p_value < 0.01;
  if (cal.model_rejected)
    cal.warnings.push_back(fmt::format(
        "model check: chi2 = {:.4g} with {} dof (p = {:.3g}): the run means scatter more than their noise "
        "(bias not repeatable between attitudes, g-sensitivity, rate error or nonlinearity)",
        chi2, cal.dof, cal.chi2_p_value));
  cal.status = CalibrationStatus::kConverged;
  cal.iterations = 1;
  cal.termination = fmt::format("CLOSED FORM (whole-turn means of {} runs, 3 up-axis groups)", data.size());
  return res;
}

std::vector<SessionRotation> RateRunsFromSession(const Session& session, double vertical_tolerance_deg) {
  std::vector<SessionRotation> out;
  for (const auto& r : session.rotations) {
    const Eigen::Vector3d a = AxisInNav(r);
    if (std::fabs(a.z()) >= std::cos(vertical_tolerance_deg * units::kDeg)) out.push_back(r);
  }
  if (out.empty())
    throw Error(fmt::format(
        "session has no rotation about the vertical (within {} deg) among its {} rotations; the rate test needs "
        "constant-rate turns about the vertical with each body axis up in turn",
        vertical_tolerance_deg, session.rotations.size()));
  return out;
}

}  // namespace strapcal
