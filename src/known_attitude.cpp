#include "strapcal/known_attitude.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "strapcal/error.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/units.hpp"
#include "strapcal/statistics.hpp"

namespace strapcal {
namespace {

constexpr const char* kAxisName[3] = {"x", "y", "z"};

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

// Columns of axis i's design: 0 = bias, then the u_j of `inputs`, then u_i² when `quad`.
struct AxisDesign {
  std::vector<int> inputs;  // which u_j enter
  bool quad = false;
  int size() const { return 1 + static_cast<int>(inputs.size()) + (quad ? 1 : 0); }
  std::string Name(int i, int q) const {  // user-facing parameter name
    if (q == 0) return fmt::format("bias_{}", kAxisName[i]);
    if (q <= static_cast<int>(inputs.size())) {
      const int j = inputs[q - 1];
      return j == i ? fmt::format("scale_factor_{}", kAxisName[i])
                    : fmt::format("misalignment_{}{}", kAxisName[i], kAxisName[j]);
    }
    return fmt::format("second_order_{}", kAxisName[i]);
  }
  std::string RawName(int i, int q) const {  // covariance parameter name
    if (q == 0) return fmt::format("bias_{}", kAxisName[i]);
    if (q <= static_cast<int>(inputs.size())) return fmt::format("M_{}{}", kAxisName[i], kAxisName[inputs[q - 1]]);
    return fmt::format("c2_{}", kAxisName[i]);
  }
};

Eigen::MatrixXd DesignMatrix(const std::vector<Eigen::Vector3d>& u, int i, const AxisDesign& d) {
  const int P = static_cast<int>(u.size());
  Eigen::MatrixXd A(P, d.size());
  for (int p = 0; p < P; ++p) {
    A(p, 0) = 1.0;
    for (std::size_t k = 0; k < d.inputs.size(); ++k) A(p, 1 + static_cast<int>(k)) = u[p](d.inputs[k]);
    if (d.quad) A(p, d.size() - 1) = u[p](i) * u[p](i);
  }
  return A;
}

// Null directions of the column-normalized weighted design: indices of the
// parameters involved (empty when full rank).
std::vector<int> UnseenParameters(const Eigen::MatrixXd& Aw, double tol, double* cond) {
  Eigen::MatrixXd An = Aw;
  for (int q = 0; q < An.cols(); ++q) {
    const double n = An.col(q).norm();
    if (n > 0) An.col(q) /= n;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(An, Eigen::ComputeFullV);
  const Eigen::VectorXd s = svd.singularValues();
  const Eigen::Index nc = An.cols();
  Eigen::VectorXd sv = Eigen::VectorXd::Zero(nc);
  sv.head(s.size()) = s;
  const double smax = sv.maxCoeff();
  if (cond) *cond = sv.minCoeff() > 0 ? (smax * smax) / (sv.minCoeff() * sv.minCoeff()) : INFINITY;
  std::vector<int> out;
  for (Eigen::Index k = 0; k < nc; ++k) {
    if (sv(k) > tol * smax) continue;
    for (Eigen::Index q = 0; q < nc; ++q)
      if (std::fabs(svd.matrixV()(q, k)) > 1e-3 && std::find(out.begin(), out.end(), q) == out.end())
        out.push_back(static_cast<int>(q));
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace

const char* ToString(KnownAttitudeModel m) {
  switch (m) {
    case KnownAttitudeModel::kBiasScale: return "bias-scale";
    case KnownAttitudeModel::kMisalignment: return "misalignment";
    case KnownAttitudeModel::kSecondOrder: return "second-order";
  }
  return "?";
}

KnownAttitudeModel ParseKnownAttitudeModel(const std::string& word) {
  for (auto m : {KnownAttitudeModel::kBiasScale, KnownAttitudeModel::kMisalignment, KnownAttitudeModel::kSecondOrder})
    if (word == ToString(m)) return m;
  throw UsageError(fmt::format(
      "unknown known-attitude model \"{}\"; expected one of bias-scale, misalignment, second-order", word));
}

std::string KnownAttitudeOptions::Validate() const {
  if (!(pointing_sd_arcsec >= 0.0) || !std::isfinite(pointing_sd_arcsec))
    return fmt::format("invalid option: pointing_sd_arcsec = {} (arcsec); expected >= 0", pointing_sd_arcsec);
  if (!(table_pointing_error_arcsec >= 0.0) || !std::isfinite(table_pointing_error_arcsec))
    return fmt::format("invalid option: table_pointing_error_arcsec = {} (arcsec); expected >= 0",
                       table_pointing_error_arcsec);
  if (!(rank_tolerance > 0.0 && rank_tolerance < 1.0))
    return fmt::format("invalid option: rank_tolerance = {} (1); expected in (0, 1)", rank_tolerance);
  return "";
}

std::string KnownAttitudeResult::BriefReport() const {
  const auto& c = calibration;
  double rms = 0.0;
  for (const auto& r : position_residuals) rms += r.cwiseQuotient(c.scale_factor).squaredNorm();
  rms = position_residuals.empty() ? 0.0 : std::sqrt(rms / (3.0 * static_cast<double>(position_residuals.size())));
  return fmt::format("known-attitude: {} positions, {} {}, rms residual {:.3g} {}, chi2 {:.4g}/{} (p {:.3g}){}",
                     position_residuals.size(), ToString(c.sensor), c.model, rms, InputUnit(c.sensor), c.chi2,
                     c.dof, c.chi2_p_value, c.model_rejected ? ", MODEL REJECTED" : "");
}

KnownAttitudeResult KnownAttitudeCalibrate(const std::vector<PositionMean>& positions, const Site& site,
                                           const KnownAttitudeOptions& options) {
  if (const std::string bad = options.Validate(); !bad.empty()) throw UsageError(bad);
  const Sensor sensor = options.sensor;
  const std::string who = fmt::format("known attitude ({})", ToString(sensor));
  const Eigen::Vector3d ref_n = sensor == Sensor::kAccel ? site.SpecificForceEnu() : site.EarthRateEnu();
  const double R = ref_n.norm();
  if (!(R > 0.0)) throw Error(who + ": the site's reference magnitude is zero (set gravity / Earth rate)");

  // Inputs and observations.
  const int P = static_cast<int>(positions.size());
  std::vector<Eigen::Vector3d> u(P), y(P), sem(P);
  for (int p = 0; p < P; ++p) {
    const PositionMean& m = positions[p];
    const std::string label = m.label.empty() ? fmt::format("#{}", p + 1) : m.label;
    if (!m.c_b_n)
      throw Error(fmt::format("{}: position \"{}\" has no commanded attitude (c_b_n); known-attitude least "
                              "squares needs the table's commanded orientation of every position",
                              who, label));
    if (!m.c_b_n->allFinite())
      throw Error(fmt::format("{}: position \"{}\": commanded attitude is not finite", who, label));
    y[p] = sensor == Sensor::kAccel ? m.accel : m.gyro;
    sem[p] = sensor == Sensor::kAccel ? m.accel_sem : m.gyro_sem;
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(y[p](i)))
        throw Error(fmt::format("{}: position \"{}\": mean {} {} output is not finite ({} counts)", who, label,
                                ToString(sensor), kAxisName[i], y[p](i)));
      if (!std::isfinite(sem[p](i)) || sem[p](i) < 0.0)
        throw Error(fmt::format("{}: position \"{}\": standard error of the {} {} mean is {} (counts); expected a "
                                "finite value >= 0",
                                who, label, ToString(sensor), kAxisName[i], sem[p](i)));
    }
    u[p] = m.c_b_n->transpose() * ref_n;
  }

  // Design per axis.
  const KnownAttitudeModel model = options.model;
  AxisDesign base[3];
  for (int i = 0; i < 3; ++i) {
    if (model == KnownAttitudeModel::kBiasScale) base[i].inputs = {i};
    else base[i].inputs = {0, 1, 2};
  }
  const int n_base = base[0].size();
  const int n_want = n_base + (model == KnownAttitudeModel::kSecondOrder ? 1 : 0);
  if (P < n_base) {
    const char* what = model == KnownAttitudeModel::kBiasScale ? "bias, scale factor"
                                                               : "bias, scale factor, 2 misalignments";
    throw Error(fmt::format("{}: {} position(s) for {} parameters per axis ({}); need at least {} positions", who,
                            P, n_base, what, n_base));
  }

  KnownAttitudeResult res;
  TriadCalibration& cal = res.calibration;
  cal.sensor = sensor;
  cal.model = model == KnownAttitudeModel::kBiasScale ? "m6" : model == KnownAttitudeModel::kMisalignment ? "m12" : "m15";
  res.reference = R;
  res.input_error_per_arcsec = R * units::kArcsec;

  // Weights per axis.
  Eigen::MatrixXd W(P, 3);
  bool weighted[3];
  for (int i = 0; i < 3; ++i) {
    weighted[i] = true;
    for (int p = 0; p < P; ++p) weighted[i] = weighted[i] && sem[p](i) > 0.0;
    for (int p = 0; p < P; ++p) W(p, i) = weighted[i] ? 1.0 / sem[p](i) : 1.0;  // sqrt of weight
  }
  // Whitening per axis: diag(1/sem), or with a covariance of the means across
  // positions L⁻¹ (C = L Lᵀ): generalized least squares, docs/theory.md §15.3.
  const bool correlated = options.mean_covariance[0].size() > 0 || options.mean_covariance[1].size() > 0 ||
                          options.mean_covariance[2].size() > 0;
  if (correlated) CheckMeanCovariance(who, sensor, options.mean_covariance, static_cast<std::size_t>(P));
  Eigen::MatrixXd Wm[3];
  for (int i = 0; i < 3; ++i) {
    if (!correlated) {
      Wm[i] = W.col(i).asDiagonal();
      continue;
    }
    Eigen::LLT<Eigen::MatrixXd> llt(options.mean_covariance[i]);
    if (llt.info() != Eigen::Success)
      throw Error(fmt::format("{}: the covariance of the {} {} means is not positive definite", who, ToString(sensor),
                              kAxisName[i]));
    Wm[i] = llt.matrixL().solve(Eigen::MatrixXd::Identity(P, P));
    weighted[i] = true;
  }
  std::vector<Eigen::MatrixXd> bound_covs(3);

  // Rank checks: the base model must be seen; the quadratic term is dropped when not.
  AxisDesign design[3];
  std::vector<std::string> unseen;
  double cond_max = 0.0;
  for (int i = 0; i < 3; ++i) {
    design[i] = base[i];
    const Eigen::MatrixXd Aw = Wm[i] * DesignMatrix(u, i, base[i]);
    double cond = 0;
    for (int q : UnseenParameters(Aw, options.rank_tolerance, &cond)) unseen.push_back(base[i].Name(i, q));
    cond_max = std::max(cond_max, cond);
  }
  if (!unseen.empty()) {
    Eigen::MatrixXd U(3, P);
    for (int p = 0; p < P; ++p) U.col(p) = u[p] / R;
    const Eigen::Index dirs = Eigen::JacobiSVD<Eigen::MatrixXd>(U).setThreshold(1e-6).rank();
    std::string list;
    for (const auto& s : unseen) list += (list.empty() ? "" : ", ") + s;
    throw Error(fmt::format("{}: singular design: the {} positions do not determine {} (their inputs span {} "
                            "independent direction(s)); add positions that excite the unseen axes, or fit fewer "
                            "parameters",
                            who, P, list, dirs));
  }
  if (model == KnownAttitudeModel::kSecondOrder) {
    for (int i = 0; i < 3; ++i) {
      AxisDesign d = base[i];
      d.quad = true;
      const Eigen::MatrixXd Aw = Wm[i] * DesignMatrix(u, i, d);
      double cond = 0;
      if (P < n_want || !UnseenParameters(Aw, options.rank_tolerance, &cond).empty()) {
        res.second_order_dropped.push_back(i);
        cal.warnings.push_back(fmt::format(
            "second-order term K2_{} dropped: this design cannot separate u_{}^2 from bias, scale factor and "
            "misalignment (e.g. |u_{}| takes only two values)",
            kAxisName[i], kAxisName[i], kAxisName[i]));
      } else {
        design[i] = d;
        cond_max = std::max(cond_max, cond);
      }
    }
  }
  cal.condition_number = cond_max;

  // Per-axis weighted least squares.
  const double sig_theta = options.table_pointing_error_arcsec * units::kArcsec;
  Eigen::Vector3d c2 = Eigen::Vector3d::Zero(), c2_var = Eigen::Vector3d::Zero();
  Eigen::Vector3d B = Eigen::Vector3d::Zero();
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  std::vector<Eigen::MatrixXd> covs(3);
  std::vector<Eigen::VectorXd> params(3);
  Eigen::Vector3d chi2_axis = Eigen::Vector3d::Zero();
  int n_fitted = 0;
  for (int i = 0; i < 3; ++i) {
    const AxisDesign& d = design[i];
    const Eigen::MatrixXd A = DesignMatrix(u, i, d);
    Eigen::MatrixXd Aw = Wm[i] * A;
    Eigen::VectorXd yi(P);
    for (int p = 0; p < P; ++p) yi(p) = y[p](i);
    Eigen::VectorXd yw = Wm[i] * yi;
    Eigen::VectorXd th = Aw.colPivHouseholderQr().solve(yw);
    // A known pointing error: each position's variance gets |g_p|²σ², g_p = ∂y_i/∂θ_p
    // at the first fit (docs/known_attitude.md), added to the covariance of the
    // means (diagonal, or across positions), then the weighted fit again.
    const double sig_known = options.pointing_sd_arcsec * units::kArcsec;
    if (sig_known > 0.0 && weighted[i]) {
      Eigen::Vector3d dydu = Eigen::Vector3d::Zero();
      for (std::size_t k = 0; k < d.inputs.size(); ++k) dydu(d.inputs[k]) = th(1 + static_cast<int>(k));
      const double c2_first = d.quad ? th(d.size() - 1) : 0.0;
      Eigen::MatrixXd C(P, P);
      if (correlated) {
        C = options.mean_covariance[i];
      } else {
        C.setZero();
        for (int p = 0; p < P; ++p) C(p, p) = sem[p](i) * sem[p](i);
      }
      for (int p = 0; p < P; ++p) {
        Eigen::Vector3d dp = dydu;
        if (d.quad) dp(i) += 2.0 * c2_first * u[p](i);
        const double gp = (dp.transpose() * positions[p].c_b_n->transpose() * Skew(ref_n)).norm();
        C(p, p) += gp * gp * sig_known * sig_known;
      }
      Eigen::LLT<Eigen::MatrixXd> llt(C);
      if (llt.info() != Eigen::Success)
        throw Error(fmt::format("{}: the covariance of the {} {} means with the pointing error is not positive "
                                "definite", who, ToString(sensor), kAxisName[i]));
      Wm[i] = llt.matrixL().solve(Eigen::MatrixXd::Identity(P, P));
      Aw = Wm[i] * A;
      yw = Wm[i] * yi;
      th = Aw.colPivHouseholderQr().solve(yw);
    }
    const Eigen::MatrixXd Finv = (Aw.transpose() * Aw).inverse();
    const Eigen::VectorXd r = yi - A * th;
    const double chi2 = (Wm[i] * r).squaredNorm();
    const int dof = P - d.size();
    n_fitted += d.size();
    Eigen::MatrixXd cov = Finv;
    bound_covs[i] = Finv;
    if (correlated) {
      // The noise model is the σ; the scatter inflates it only when chi2 rejects the model.
      chi2_axis(i) = chi2;
      if (dof >= 3 && Chi2PValue(chi2, dof) < 0.01) cov *= chi2 / dof;
    } else if (weighted[i]) {
      chi2_axis(i) = chi2;
      if (dof >= 3 && chi2 / dof > 1.0) cov *= chi2 / dof;
    } else {
      cov *= dof > 0 ? chi2 / dof : 0.0;  // chi2 is the plain rss here
      cal.warnings.push_back(fmt::format("{} axis: some position means have no standard error; {}", kAxisName[i],
                                         dof > 0 ? "1-sigma from the residual scatter only"
                                                 : "no 1-sigma available (exactly determined)"));
    }
    covs[i] = cov;
    params[i] = th;
    B(i) = th(0);
    for (std::size_t k = 0; k < d.inputs.size(); ++k) M(i, d.inputs[k]) = th(1 + static_cast<int>(k));
    if (d.quad) c2(i) = th(d.size() - 1);
    // Effect of a random pointing error: δy_pi = (∂y_i/∂u)ᵀ C_n^b [r×] δθ_p.
    if (sig_theta > 0.0) {
      const Eigen::MatrixXd L = Finv * Aw.transpose() * Wm[i];  // params = L y
      Eigen::VectorXd var = Eigen::VectorXd::Zero(d.size());
      for (int p = 0; p < P; ++p) {
        Eigen::Vector3d dydu = Eigen::Vector3d::Zero();
        for (std::size_t k = 0; k < d.inputs.size(); ++k) dydu(d.inputs[k]) = th(1 + static_cast<int>(k));
        if (d.quad) dydu(i) += 2.0 * c2(i) * u[p](i);
        const Eigen::RowVector3d g = dydu.transpose() * positions[p].c_b_n->transpose() * Skew(ref_n);
        var += L.col(p).cwiseAbs2() * g.squaredNorm() * sig_theta * sig_theta;
      }
      res.pointing_bias_sd(i) = std::sqrt(var(0));
      const int qs = 1 + static_cast<int>(std::find(d.inputs.begin(), d.inputs.end(), i) - d.inputs.begin());
      res.pointing_scale_factor_sd(i) = std::sqrt(var(qs));
    }
  }
  res.coefficients = M;

  // Derived parameters and their 1σ (delta method).
  cal.bias = B;
  cal.scale_factor = M.diagonal();
  Eigen::Matrix3d E = Eigen::Matrix3d::Zero(), E_sd = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i) {
    const AxisDesign& d = design[i];
    const Eigen::MatrixXd& cv = covs[i];
    const int qi = 1 + static_cast<int>(std::find(d.inputs.begin(), d.inputs.end(), i) - d.inputs.begin());
    const double K = M(i, i);
    cal.bias_sd(i) = std::sqrt(cv(0, 0));
    cal.scale_factor_sd(i) = std::sqrt(cv(qi, qi));
    for (std::size_t k = 0; k < d.inputs.size(); ++k) {
      const int j = d.inputs[k];
      if (j == i) continue;
      const int q = 1 + static_cast<int>(k);
      E(i, j) = M(i, j) / K;
      const double v = cv(q, q) + E(i, j) * E(i, j) * cv(qi, qi) - 2.0 * E(i, j) * cv(q, qi);
      E_sd(i, j) = std::sqrt(std::max(0.0, v)) / std::fabs(K);
    }
    if (d.quad) {
      const int q = d.size() - 1;
      const double k2 = c2(i) / K;
      const double v = cv(q, q) + k2 * k2 * cv(qi, qi) - 2.0 * k2 * cv(q, qi);
      c2(i) = k2;
      c2_var(i) = std::max(0.0, v) / (K * K);
    }
    if (cal.scale_factor_sd(i) > 1e-2 * std::fabs(K))
      cal.warnings.push_back(fmt::format(
          "scale factor {} is weakly determined by this design: 1-sigma = {:.3g} % of K{}", kAxisName[i],
          100.0 * cal.scale_factor_sd(i) / std::fabs(K),
          sensor == Sensor::kGyro ? " (static Earth-rate input is only 15 deg/h)" : ""));
  }
  if (sig_theta > 0.0)
    for (int i = 0; i < 3; ++i)
      if (res.pointing_bias_sd(i) > cal.bias_sd(i))
        cal.warnings.push_back(fmt::format(
            "table pointing error {} arcsec: bias {} 1-sigma from pointing {:.3g} {} is {:.3g} x its noise 1-sigma",
            options.table_pointing_error_arcsec, kAxisName[i], res.pointing_bias_sd(i) / std::fabs(M(i, i)),
            InputUnit(sensor), res.pointing_bias_sd(i) / std::max(cal.bias_sd(i), 1e-300)));
  if (model != KnownAttitudeModel::kBiasScale) {
    cal.misalignment = E;
    cal.misalignment_sd = E_sd;
  }
  if (model == KnownAttitudeModel::kSecondOrder) {
    cal.second_order = c2;
    cal.second_order_sd = c2_var.cwiseSqrt();
  }

  // Covariance of the raw parameters (block diagonal), dilution.
  int n_par = 0;
  for (int i = 0; i < 3; ++i) n_par += design[i].size();
  cal.covariance = Eigen::MatrixXd::Zero(n_par, n_par);
  cal.dilution = Eigen::VectorXd::Zero(n_par);
  int off = 0;
  for (int i = 0; i < 3; ++i) {
    const int n = design[i].size();
    cal.covariance.block(off, off, n, n) = covs[i];
    if (correlated) {
      if (cal.bound_sd.size() == 0) cal.bound_sd = Eigen::VectorXd::Zero(n_par);
      cal.bound_sd.segment(off, n) = bound_covs[i].diagonal().cwiseMax(0).cwiseSqrt();
    }
    const Eigen::MatrixXd A = Wm[i] * DesignMatrix(u, i, design[i]);
    const Eigen::MatrixXd F = A.transpose() * A;
    const Eigen::VectorXd dn = F.diagonal().cwiseSqrt();
    const Eigen::MatrixXd Fn = dn.cwiseInverse().asDiagonal() * F * dn.cwiseInverse().asDiagonal();
    cal.dilution.segment(off, n) = Fn.inverse().diagonal().cwiseSqrt();
    for (int q = 0; q < n; ++q) cal.parameter_names.push_back(design[i].RawName(i, q));
    off += n;
  }

  // Residuals, model check.
  Eigen::Matrix3d Minv = M.inverse();
  for (int p = 0; p < P; ++p) {
    Eigen::Vector3d model_y = B + M * u[p];
    for (int i = 0; i < 3; ++i)
      if (design[i].quad) model_y(i) += c2(i) * M(i, i) * u[p](i) * u[p](i);
    const Eigen::Vector3d r = y[p] - model_y;
    res.position_residuals.push_back(r);
    const Eigen::Vector3d u_hat = Minv * (y[p] - B);
    PositionResidual pr;
    pr.label = positions[p].label.empty() ? fmt::format("#{}", p + 1) : positions[p].label;
    pr.norm_before = 0.0;
    pr.norm_after = u_hat.norm() - R;
    pr.extra = (Minv * r).norm();
    pr.sigma = (Minv * sem[p]).norm();
    cal.residuals.push_back(pr);
  }
  int n_obs = 0;
  for (int i = 0; i < 3; ++i)
    if (weighted[i]) n_obs += P;
  int n_par_w = 0;
  for (int i = 0; i < 3; ++i)
    if (weighted[i]) n_par_w += design[i].size();
  cal.chi2 = chi2_axis.sum();
  cal.dof = n_obs - n_par_w;
  cal.chi2_p_value = Chi2PValue(cal.chi2, cal.dof);
  cal.model_rejected = cal.dof > 0 && cal.chi2_p_value < 0.01;
  if (cal.model_rejected)
    cal.warnings.push_back(fmt::format(
        "model check: chi2 = {:.4g} with {} dof (p = {:.3g}): residuals exceed the position noise (table pointing "
        "error, unmodelled terms or drift); 1-sigma inflated by the residual scatter",
        cal.chi2, cal.dof, cal.chi2_p_value));
  (void)n_fitted;
  cal.status = CalibrationStatus::kConverged;
  cal.iterations = 1;
  cal.termination = fmt::format("LINEAR LEAST SQUARES ({} positions, {} parameters, condition {:.3g})", P, n_par,
                                cond_max);
  if (correlated && cal.model_rejected) {
    // Residuals beyond the noise model (table pointing error, unmodelled terms): they are not
    // correlated like the noise, so GLS's χ²-inflated σ would be wrong; solve as independent
    // positions, whose σ the residual scatter inflates (Monte Carlo: docs/theory.md §15.6).
    KnownAttitudeOptions independent = options;
    independent.mean_covariance = {};
    KnownAttitudeResult again = KnownAttitudeCalibrate(positions, site, independent);
    again.calibration.warnings.push_back(fmt::format(
        "the correlated noise model of the means is rejected (chi2 = {:.4g} with {} dof): solved as independent "
        "positions instead", cal.chi2, cal.dof));
    return again;
  }
  return res;
}

}  // namespace strapcal
