#include "strapcal/rotation_integration.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "parallel.hpp"
#include "strapcal/error.hpp"
#include "strapcal/levenberg_marquardt.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

using Eigen::Matrix3d;
using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;

Matrix3d Hat(const Vector3d& v) {
  Matrix3d m;
  m << 0, -v(2), v(1), v(2), 0, -v(0), -v(1), v(0), 0;
  return m;
}

// Exp(phi) and, when jr != nullptr, the right Jacobian Jr(phi) of SO(3).
Matrix3d ExpSO3(const Vector3d& phi, Matrix3d* jr) {
  const double th2 = phi.squaredNorm();
  const Matrix3d K = Hat(phi);
  const Matrix3d K2 = K * K;
  double a, b, c, d;  // sin/th, (1-cos)/th², and for Jr: (1-cos)/th², (th-sin)/th³
  if (th2 < 1e-12) {
    a = 1 - th2 / 6;
    b = 0.5 - th2 / 24;
    d = 1.0 / 6 - th2 / 120;
  } else {
    const double th = std::sqrt(th2);
    a = std::sin(th) / th;
    b = (1 - std::cos(th)) / th2;
    d = (th - std::sin(th)) / (th2 * th);
  }
  c = b;
  if (jr) *jr = Matrix3d::Identity() - c * K + d * K2;
  return Matrix3d::Identity() + a * K + b * K2;
}

struct Transition {
  std::size_t from = 0, to = 0;  // integrate steps j in [from, to): samples j -> j+1
  Vector3d v0, v1;               // unit specific force before and after (1)
  Vector3d b0, b1;               // gyro rest means before and after (counts)
  double sigma = 0;              // predicted 1-sigma of one residual component from white noise (rad)
  std::string label;
  int whole_turns = 0;           // N > 0: a whole turn back to the start, its angle about the vertical known
  // g-sensitivity: per step, G (f_j - f interpolated between the rests) (counts); empty when not modelled.
  std::vector<Vector3d> dbias;
  // Gyro samples from..to when they are not the recording's (the time offset's shifted gyro); else empty.
  std::vector<Vector3d> gyro;
};

struct Problem {
  const Recording* rec = nullptr;
  std::vector<Transition> tr;
  bool fit_bias = false;
  bool local_bias = false;       // bias interpolated between the rests around each motion
  int n = 9;
  double w_heading = 0;          // weight of a whole turn's heading residual (1): sigma_gravity / sigma_heading
  unsigned threads = 1;          // transitions integrated in parallel (1)
};

// Inverse right Jacobian of SO(3) at phi.
Matrix3d JrInv(const Vector3d& phi) {
  const double th = phi.norm();
  const Matrix3d K = Hat(phi);
  if (th < 1e-6) return Matrix3d::Identity() + 0.5 * K + K * K / 12.0;
  return Matrix3d::Identity() + 0.5 * K + (1.0 / (th * th) - (1 + std::cos(th)) / (2 * th * std::sin(th))) * K * K;
}

// Log of a rotation near the identity (rad).
Vector3d LogSO3(const Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

void Unpack(const VectorXd& p, const Vector3d& b_fixed, bool fit_bias, Matrix3d* M, Vector3d* b) {
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) (*M)(i, j) = p(3 * i + j);
  *b = fit_bias ? Vector3d(p.segment<3>(9)) : b_fixed;
}

// The body rotation over samples [from, to] by the rate M (ȳ_j - b_j) dt_j
// (midpoint rate, exact exponential per step), the bias b_j interpolated
// linearly in time from b0 at t[from] to b1 at t[to]; y[j - from] is the gyro
// sample j (counts). `per_step(R, jr, dt, yb)` sees each step's accumulated R,
// right Jacobian and rate input (for the Jacobian).
template <typename F>
Matrix3d Integrate(const Recording& rec, const Vector3d* y, std::size_t from, std::size_t to, const Matrix3d& M,
                   const Vector3d& b0, const Vector3d& b1, bool want_jr, F&& per_step,
                   const std::vector<Vector3d>* dbias = nullptr) {
  const auto& t = rec.t;
  Matrix3d R = Matrix3d::Identity();
  Matrix3d jr;
  const double t0 = t[from], span = t[to] - t[from];
  for (std::size_t j = from; j < to; ++j) {
    const double dt = t[j + 1] - t[j];
    const Vector3d bj = b0 + (0.5 * (t[j] + t[j + 1]) - t0) / span * (b1 - b0);
    Vector3d yb = 0.5 * (y[j - from] + y[j + 1 - from]) - bj;
    if (dbias && !dbias->empty()) yb -= (*dbias)[j - from];
    R = R * ExpSO3(M * yb * dt, want_jr ? &jr : nullptr);
    per_step(R, jr, dt, yb);
  }
  return R;
}
template <typename F>
Matrix3d Integrate(const Recording& rec, std::size_t from, std::size_t to, const Matrix3d& M, const Vector3d& b0,
                   const Vector3d& b1, bool want_jr, F&& per_step, const std::vector<Vector3d>* dbias = nullptr) {
  return Integrate(rec, &rec.gyro[from], from, to, M, b0, b1, want_jr, std::forward<F>(per_step), dbias);
}

// Residuals (3 per transition) and optionally the Jacobian (3T x n).
// Rows: 3 per transition (gravity direction), then 1 per whole turn in
// `which` (its rotation about the vertical, weighted by w_heading).
// Each transition is integrated on its own and writes only its own rows, so
// the transitions run in parallel (pb.threads) with results bit-identical to
// one thread.
// At most `max_threads` threads (pb.threads when 0).
void Evaluate(const Problem& pb, const Matrix3d& M, const Vector3d& b, const std::vector<std::size_t>& which,
              VectorXd* r, MatrixXd* J, std::vector<Eigen::RowVectorXd>* heading_rows = nullptr,
              unsigned max_threads = 0) {
  std::vector<Eigen::Index> hrows(which.size(), -1);  // each whole turn's heading row
  Eigen::Index hrow = 3 * static_cast<Eigen::Index>(which.size());
  std::size_t steps = 0;
  for (std::size_t w = 0; w < which.size(); ++w) {
    if (pb.tr[which[w]].whole_turns > 0) hrows[w] = hrow++;
    steps += pb.tr[which[w]].to - pb.tr[which[w]].from;
  }
  r->resize(hrow);
  if (J) J->setZero(r->size(), pb.n);
  std::vector<Eigen::RowVectorXd> rows(heading_rows ? which.size() : 0);
  auto one = [&](std::size_t w) {
    const Transition& T = pb.tr[which[w]];
    Eigen::Matrix<double, 3, 12> S = Eigen::Matrix<double, 3, 12>::Zero();
    const Vector3d* y = T.gyro.empty() ? &pb.rec->gyro[T.from] : T.gyro.data();
    const Matrix3d R = Integrate(*pb.rec, y, T.from, T.to, M, pb.local_bias ? T.b0 : b, pb.local_bias ? T.b1 : b,
                                 J != nullptr || heading_rows != nullptr,
                                 [&](const Matrix3d& Rj, const Matrix3d& jr, double dt, const Vector3d& yb) {
                                   if (!J && !heading_rows) return;
                                   const Matrix3d Q = Rj * jr * dt;
                                   for (int a = 0; a < 3; ++a) S.block<3, 3>(0, 3 * a) += Q.col(a) * yb.transpose();
                                   if (pb.fit_bias) S.block<3, 3>(0, 9) -= Q * M;
                                 },
                                 &T.dbias);
    const Vector3d vh = R.transpose() * T.v0;
    r->segment<3>(3 * static_cast<Eigen::Index>(w)) = vh - T.v1;
    if (J) J->block(3 * static_cast<Eigen::Index>(w), 0, 3, pb.n) = Hat(vh) * R.transpose() * S.leftCols(pb.n);
    if (T.whole_turns > 0) {
      // N x 360 deg is the identity: what is left is the miss, seen by gravity
      // except about the vertical, where it is known to turn_heading_sd.
      const Vector3d phi = LogSO3(R);
      (*r)(hrows[w]) = pb.w_heading * T.v0.dot(phi);
      if (J || heading_rows) {
        const Eigen::RowVectorXd row = T.v0.transpose() * JrInv(phi) * R.transpose() * S.leftCols(pb.n);
        if (J) J->row(hrows[w]) = pb.w_heading * row;
        if (heading_rows) rows[w] = row;
      }
    }
  };
  // Threads only for work that pays for starting them (about 1 ms of steps each).
  const unsigned threads =
      static_cast<unsigned>(std::min<std::size_t>(max_threads > 0 ? max_threads : pb.threads, 1 + steps / 4096));
  ParallelFor(which.size(), threads, one);
  if (heading_rows)
    for (std::size_t w = 0; w < which.size(); ++w)
      if (hrows[w] >= 0) heading_rows->push_back(std::move(rows[w]));
}

double Cost(const Problem& pb, const Matrix3d& M, const Vector3d& b, const std::vector<std::size_t>& which,
            unsigned max_threads = 0) {
  VectorXd r;
  Evaluate(pb, M, b, which, &r, nullptr, nullptr, max_threads);
  return r.squaredNorm();
}

// Reported parameters q = [K(3), B(3), E_xy, E_xz, E_yx, E_yz, E_zx, E_zy] from p.
VectorXd Reported(const VectorXd& p, const Vector3d& b_fixed, bool fit_bias) {
  Matrix3d M;
  Vector3d b;
  Unpack(p, b_fixed, fit_bias, &M, &b);
  const Matrix3d Mi = M.inverse();
  VectorXd q(12);
  for (int i = 0; i < 3; ++i) q(i) = Mi(i, i);
  q.segment<3>(3) = b;
  int k = 6;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) q(k++) = Mi(i, j) / Mi(i, i);
  return q;
}

// The gyro samples [from, to] of `rec` moved earlier by tau (s): sample j
// becomes the gyro at t_j + tau, linear between samples (held at the ends).
// A gyro that lags the accelerometers by tau is aligned by it. Only the span
// is made: the recording is not copied.
std::vector<Vector3d> ShiftGyro(const Recording& rec, std::size_t from, std::size_t to, double tau) {
  const auto& t = rec.t;
  const std::size_t n = rec.size();
  std::vector<Vector3d> out(to - from + 1);
  // The last sample at or before t_from + tau, then walked along as j grows.
  std::size_t k = static_cast<std::size_t>(std::upper_bound(t.begin(), t.end(), t[from] + tau) - t.begin());
  k = k > 0 ? k - 1 : 0;
  for (std::size_t j = from; j <= to; ++j) {
    const double tj = t[j] + tau;
    while (k + 1 < n && t[k + 1] <= tj) ++k;
    while (k > 0 && t[k] > tj) --k;
    if (tj <= t[0]) {
      out[j - from] = rec.gyro[0];
    } else if (k + 1 >= n) {
      out[j - from] = rec.gyro[n - 1];
    } else {
      const double x = (tj - t[k]) / (t[k + 1] - t[k]);
      out[j - from] = rec.gyro[k] + x * (rec.gyro[k + 1] - rec.gyro[k]);
    }
  }
  return out;
}

// 1-sigma of each entry of δM M⁻¹ for a calibration's map M = (I + E)⁻¹ diag(1/K):
// the relative sigma of K on the diagonal, that of E off it (1).
Matrix3d RelativeMapSd(const TriadCalibration& c) {
  Matrix3d s = c.misalignment_sd.value_or(Matrix3d::Zero());
  for (int i = 0; i < 3; ++i) s(i, i) = c.scale_factor(i) != 0 ? c.scale_factor_sd(i) / std::abs(c.scale_factor(i)) : 0.0;
  return s;
}

}  // namespace

const char* ToString(GyroBiasMode m) {
  switch (m) {
    case GyroBiasMode::kRestInterpolated: return "rest-interpolated";
    case GyroBiasMode::kRestMean: return "rest-mean";
    case GyroBiasMode::kFit: return "fit";
  }
  return "?";
}
GyroBiasMode ParseGyroBiasMode(const std::string& s) {
  if (s == "rest-interpolated") return GyroBiasMode::kRestInterpolated;
  if (s == "rest-mean") return GyroBiasMode::kRestMean;
  if (s == "fit") return GyroBiasMode::kFit;
  throw UsageError(fmt::format("unknown gyro bias mode \"{}\"; expected rest-interpolated, rest-mean or fit", s));
}

std::string RotationIntegrationOptions::Validate() const {
  if (max_iterations < 1) return fmt::format("invalid option: max_iterations = {}; expected >= 1", max_iterations);
  if (!(tolerance > 0)) return fmt::format("invalid option: tolerance = {} (1); expected > 0", tolerance);
  if (!(cost_tolerance >= 0)) return fmt::format("invalid option: cost_tolerance = {} (1); expected >= 0", cost_tolerance);
  if (min_transitions < 3) return fmt::format("invalid option: min_transitions = {}; expected >= 3", min_transitions);
  if (!(min_rotation_deg >= 0)) return fmt::format("invalid option: min_rotation_deg = {} (deg); expected >= 0", min_rotation_deg);
  if (!(turn_heading_sd_deg > 0) || !std::isfinite(turn_heading_sd_deg))
    return fmt::format("invalid option: turn_heading_sd_deg = {} (deg); expected > 0", turn_heading_sd_deg);
  for (int n : whole_turns)
    if (n < 0) return fmt::format("invalid option: whole_turns holds {}; expected N >= 0 (0: not a whole turn)", n);
  return {};
}

namespace {
// The Earth rate at each rest in counts (docs/theory.md §9.6): its vertical
// part Ω sin L along f/|f| (zero without `earth` or a latitude), and the
// variance of its horizontal part over headings, per gyro axis.
void EarthAtRests(const std::vector<StaticInterval>& rests, const TriadCalibration& accel,
                  const GSensitivityEarth* earth, std::vector<Vector3d>* vertical, std::vector<Vector3d>* var) {
  vertical->assign(rests.size(), Vector3d::Zero());
  var->assign(rests.size(), Vector3d::Zero());
  if (!earth) return;
  const Matrix3d Minv = earth->gyro_map.inverse();
  const double W = earth->earth_rate_radps;
  const double sinl = earth->latitude_deg ? std::sin(units::DegToRad(*earth->latitude_deg)) : 0.0;
  const double cos2 = earth->latitude_deg ? 1 - sinl * sinl : 2.0 / 3.0;
  for (std::size_t k = 0; k < rests.size(); ++k) {
    const Vector3d u = CalibratedInput(accel, rests[k].mean.accel).normalized();
    (*vertical)[k] = Minv * (W * sinl * u);
    const Matrix3d Ch = Minv * (0.5 * W * W * cos2 * (Matrix3d::Identity() - u * u.transpose())) * Minv.transpose();
    (*var)[k] = Ch.diagonal();
  }
}
}  // namespace

GSensitivityFit GyroGSensitivityFromRests(const std::vector<StaticInterval>& rests, const TriadCalibration& accel,
                                          const GSensitivityEarth* earth) {
  const int n = static_cast<int>(rests.size());
  if (n < 5) throw Error(fmt::format("gyro g-sensitivity: {} rests; need at least 5 (six faces)", n));
  GSensitivityFit fit;
  MatrixXd A(n, 4);
  for (int k = 0; k < n; ++k) {
    A(k, 0) = 1;
    A.block<1, 3>(k, 1) = CalibratedInput(accel, rests[k].mean.accel).transpose();
  }
  // The Earth rate at each rest, in counts (docs/theory.md §9.6): its vertical
  // part removed when the latitude is known, its horizontal part a variance.
  std::vector<Vector3d> earth_vertical, earth_var;
  EarthAtRests(rests, accel, earth, &earth_vertical, &earth_var);
  std::array<MatrixXd, 3> cov;  // per gyro axis: of (b0, G row), counts and counts per m/s^2
  double without = 0, with = 0;
  for (int i = 0; i < 3; ++i) {
    VectorXd y(n), w(n);
    for (int k = 0; k < n; ++k) {
      y(k) = rests[k].mean.gyro(i) - earth_vertical[k](i);
      const double sem = rests[k].mean.gyro_sem(i), v = sem * sem + earth_var[k](i);
      w(k) = v > 0 ? 1.0 / v : 1.0;
    }
    const MatrixXd N = A.transpose() * w.asDiagonal() * A;
    Eigen::FullPivLU<MatrixXd> lu(N);
    if (lu.rank() < 4)
      throw Error("gyro g-sensitivity: the rests' specific forces do not span three axes; record the six faces");
    const VectorXd x = lu.solve(A.transpose() * w.asDiagonal() * y);
    const VectorXd r = y - A * x;
    const double mean = (w.array() * y.array()).sum() / w.sum();
    without += (w.array() * (y.array() - mean).square()).sum();
    const double c = (w.array() * r.array().square()).sum();
    with += c;
    const MatrixXd C = lu.inverse() * std::max(1.0, n > 4 ? c / (n - 4) : 1.0);
    cov[i] = C;
    fit.b0(i) = x(0);
    fit.b0_sd(i) = std::sqrt(std::max(0.0, C(0, 0)));
    for (int j = 0; j < 3; ++j) {
      fit.g(i, j) = x(1 + j);
      fit.g_sd(i, j) = std::sqrt(std::max(0.0, C(1 + j, 1 + j)));
    }
  }
  fit.chi2_without = without;
  fit.chi2_with = with;
  fit.dof_without = 3 * (n - 1);
  fit.dof_with = 3 * (n - 4);
  const double scale = fit.dof_with > 0 ? std::max(1.0, with / fit.dof_with) : 1.0;
  fit.significant = Chi2PValue((without - with) / scale, 9) < 0.01;
  if (earth) {
    // G in rad/s per m/s^2 through the map, rows mixed by M; the axes' fits are independent.
    const Matrix3d& M = earth->gyro_map;
    Matrix3d var = Matrix3d::Zero();
    for (int a = 0; a < 3; ++a)
      for (int j = 0; j < 3; ++j)
        for (int i = 0; i < 3; ++i) var(a, j) += M(a, i) * M(a, i) * cov[i](1 + j, 1 + j);
    if (!earth->latitude_deg) var.diagonal().array() += std::pow(earth->earth_rate_radps / earth->gravity_mps2, 2) / 3;
    fit.g_si = M * fit.g;
    // The maps' own errors, first order, entries independent: G -> (I + Δg) G (I - Δa).
    const Matrix3d& G = *fit.g_si;
    const Matrix3d Sg = earth->gyro_map_relative_sd, Sa = RelativeMapSd(accel);
    for (int a = 0; a < 3; ++a)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k)
          var(a, j) += std::pow(Sg(a, k) * G(k, j), 2) + std::pow(G(a, k) * Sa(k, j), 2);
    fit.g_si_sd = var.cwiseSqrt();
  }
  return fit;
}

std::optional<GSensitivityChoice> ChooseGyroGSensitivity(const std::vector<StaticInterval>& rests,
                                                         const TriadCalibration& accel,
                                                         const GSensitivityEarth* earth) {
  if (rests.size() < 10) return std::nullopt;
  GSensitivityChoice c;
  const std::size_t h = rests.size() / 2;
  const std::vector<StaticInterval> first(rests.begin(), rests.begin() + static_cast<long>(h));
  GSensitivityFit f1;
  try {
    c.fit = GyroGSensitivityFromRests(rests, accel, earth);
    f1 = GyroGSensitivityFromRests(first, accel, earth);
  } catch (const Error&) {
    return std::nullopt;
  }
  // The first half's constant bias: the weighted mean, per axis, of the
  // gyro means less the Earth rate's vertical part (as in the fit).
  std::vector<Vector3d> ev, evar;
  EarthAtRests(rests, accel, earth, &ev, &evar);
  Vector3d mean = Vector3d::Zero(), wsum = Vector3d::Zero();
  auto weight = [&](std::size_t k, int i) {
    const double s = rests[k].mean.gyro_sem(i), v = s * s + evar[k](i);
    return v > 0 ? 1.0 / v : 1.0;
  };
  auto y = [&](std::size_t k, int i) { return rests[k].mean.gyro(i) - ev[k](i); };
  for (std::size_t k = 0; k < h; ++k)
    for (int i = 0; i < 3; ++i) mean(i) += weight(k, i) * y(k, i), wsum(i) += weight(k, i);
  mean = mean.cwiseQuotient(wsum);
  for (std::size_t k = h; k < rests.size(); ++k) {
    const Vector3d f = CalibratedInput(accel, rests[k].mean.accel);
    const Vector3d pred = f1.b0 + f1.g * f;
    for (int i = 0; i < 3; ++i) {
      c.holdout_ss_without += weight(k, i) * std::pow(y(k, i) - mean(i), 2);
      c.holdout_ss_with += weight(k, i) * std::pow(y(k, i) - pred(i), 2);
    }
  }
  c.used = c.fit.significant && c.holdout_ss_with < c.holdout_ss_without;
  c.reason = fmt::format(
      "gyro g-sensitivity {}: chi2 of the {} rests' gyro means{} {:.1f} for {} dof without it, {:.1f} for {} dof with it "
      "(F test at 1 %: {}); fitted on the first {} rests it {} the other {} (sum of squares {:.1f} against {:.1f} for "
      "a constant bias)",
      c.used ? "used" : "left out", rests.size(),
      earth && earth->latitude_deg ? " less the Earth rate's vertical part" : "", c.fit.chi2_without, c.fit.dof_without, c.fit.chi2_with,
      c.fit.dof_with, c.fit.significant ? "significant" : "not significant", h,
      c.holdout_ss_with < c.holdout_ss_without ? "predicts better" : "does not predict better",
      rests.size() - h, c.holdout_ss_with, c.holdout_ss_without);
  return c;
}

std::vector<double> AppliedGravityResiduals(const Recording& rec, const std::vector<StaticInterval>& rests,
                                            const TriadCalibration& gyro, const TriadCalibration& accel) {
  std::vector<double> out;
  for (std::size_t k = 0; k + 1 < rests.size(); ++k) {
    const std::size_t from = rests[k].i1 - 1, to = rests[k + 1].i0;
    if (!(to > from) || to >= rec.size()) throw Error("applied gravity residual: rests overlap or are out of order");
    Matrix3d R = Matrix3d::Identity();
    Vector3d w0, f;
    ApplyCalibration(&gyro, &accel, rec.gyro[from], rec.accel[from], &w0, &f);
    for (std::size_t j = from; j < to; ++j) {
      Vector3d w1;
      ApplyCalibration(&gyro, &accel, rec.gyro[j + 1], rec.accel[j + 1], &w1, &f);
      R = R * ExpSO3(0.5 * (w0 + w1) * (rec.t[j + 1] - rec.t[j]), nullptr);
      w0 = w1;
    }
    const Vector3d v0 = CalibratedInput(accel, rests[k].mean.accel).normalized();
    const Vector3d v1 = CalibratedInput(accel, rests[k + 1].mean.accel).normalized();
    out.push_back(std::acos(std::clamp((R.transpose() * v0).dot(v1), -1.0, 1.0)));
  }
  return out;
}

Eigen::Matrix3d IntegrateRotation(const Recording& rec, std::size_t from, std::size_t to, const Eigen::Matrix3d& M,
                                  const Eigen::Vector3d& b0, const Eigen::Vector3d& b1) {
  if (!(to > from) || to >= rec.size())
    throw Error(fmt::format("rotation integration: samples {} to {} are not a span of the recording's {} samples", from,
                            to, rec.size()));
  return Integrate(rec, from, to, M, b0, b1, false, [](const Matrix3d&, const Matrix3d&, double, const Vector3d&) {});
}

TriadCalibration RotationIntegrationGyro(const Recording& rec, const std::vector<StaticInterval>& iv,
                                         const TriadCalibration& accel, const RotationIntegrationOptions& o,
                                         const TriadModel* prior) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (accel.sensor != Sensor::kAccel) throw Error("rotation integration needs an accelerometer calibration");
  if (iv.size() < o.min_transitions + 1)
    throw Error(fmt::format("gyro rotation integration: {} static intervals give {} transitions; need at least {} "
                            "(option min_transitions)", iv.size(), iv.empty() ? 0 : iv.size() - 1, o.min_transitions));
  Problem pb;
  pb.rec = &rec;
  pb.fit_bias = o.bias == GyroBiasMode::kFit;
  pb.local_bias = o.bias == GyroBiasMode::kRestInterpolated;
  pb.n = pb.fit_bias ? 12 : 9;
  pb.threads = ThreadCount(static_cast<int>(o.threads), std::size_t{8}, 8);
  const bool fit_bias = pb.fit_bias;

  // Bias from the rest periods: sample-weighted mean of the gyro outputs.
  Vector3d b_rest = Vector3d::Zero();
  double nsum = 0;
  for (const auto& x : iv) {
    b_rest += x.mean.gyro * static_cast<double>(x.mean.n_samples);
    nsum += static_cast<double>(x.mean.n_samples);
  }
  b_rest /= nsum;
  Vector3d b_scatter = Vector3d::Zero();
  for (const auto& x : iv) b_scatter += (x.mean.gyro - b_rest).cwiseAbs2();
  const Vector3d b_sd = (b_scatter / static_cast<double>(iv.size() - 1)).cwiseSqrt() / std::sqrt(static_cast<double>(iv.size()));
  if (!b_rest.allFinite()) throw Error("gyro rotation integration: the gyro rest means are not finite");

  // Gravity directions from the calibrated accelerometer means.
  std::vector<Vector3d> v(iv.size());
  std::vector<double> sv(iv.size());
  for (std::size_t k = 0; k < iv.size(); ++k) {
    const Vector3d f = CalibratedInput(accel, iv[k].mean.accel);
    if (!f.allFinite() || !(f.norm() > 0))
      throw Error(fmt::format("gyro rotation integration: interval {} has no finite specific force", iv[k].mean.label));
    v[k] = f.normalized();
    sv[k] = (iv[k].mean.accel_sem.cwiseQuotient(accel.scale_factor.cwiseAbs())).norm() / f.norm() / std::sqrt(3.0);
  }
  // Peak-rate scale of the motions (counts) for the start search, and per-transition white noise.
  std::vector<double> mags;
  double white = 0;  // gyro white-noise sd of one sample (counts), from the rests
  for (const auto& x : iv) white += x.mean.gyro_sd.squaredNorm() / 3 * static_cast<double>(x.mean.n_samples);
  white = std::sqrt(white / nsum);
  std::size_t big = 0;
  for (std::size_t k = 0; k + 1 < iv.size(); ++k) {
    Transition T;
    T.from = iv[k].i1 - 1;
    T.to = iv[k + 1].i0;
    if (T.to <= T.from) throw Error("gyro rotation integration: static intervals overlap or are out of order");
    T.v0 = v[k];
    T.v1 = v[k + 1];
    T.b0 = iv[k].mean.gyro;
    T.b1 = iv[k + 1].mean.gyro;
    T.label = iv[k].mean.label + "-" + iv[k + 1].mean.label;
    // Direction noise of the two means; the angle random walk of the integral is added after the fit.
    T.sigma = std::sqrt(sv[k] * sv[k] + sv[k + 1] * sv[k + 1]);
    if (!o.whole_turns.empty()) T.whole_turns = o.whole_turns[k];
    if (o.g_sensitivity_counts) {
      // The bias follows the specific force through the motion; the rests' means already hold G f at the rests.
      const Vector3d f0 = CalibratedInput(accel, iv[k].mean.accel), f1 = CalibratedInput(accel, iv[k + 1].mean.accel);
      const double t0 = rec.t[T.from], span = rec.t[T.to] - t0;
      T.dbias.reserve(T.to - T.from);
      for (std::size_t j = T.from; j < T.to; ++j) {
        const double x = (0.5 * (rec.t[j] + rec.t[j + 1]) - t0) / span;
        const Vector3d f = CalibratedInput(accel, 0.5 * (rec.accel[j] + rec.accel[j + 1]));
        T.dbias.push_back(*o.g_sensitivity_counts * (f - (f0 + x * (f1 - f0))));
      }
    }
    for (std::size_t j = T.from; j <= T.to; j += 4) mags.push_back((rec.gyro[j] - b_rest).norm());
    if (std::acos(std::clamp(T.v0.dot(T.v1), -1.0, 1.0)) > o.min_rotation_deg * units::kDeg) ++big;
    pb.tr.push_back(T);
  }
  if (!o.whole_turns.empty() && o.whole_turns.size() != pb.tr.size())
    throw UsageError(fmt::format("rotation integration: whole_turns has {} entries for {} transitions",
                                 o.whole_turns.size(), pb.tr.size()));
  int n_turns = 0;
  for (const auto& T : pb.tr) n_turns += T.whole_turns > 0;
  if (big < 3)
    throw Error(fmt::format("gyro rotation integration: only {} of {} transitions turn the gravity direction by more "
                            "than {} deg; need at least 3 real rotations between the poses",
                            big, pb.tr.size(), o.min_rotation_deg));
  std::vector<std::size_t> all(pb.tr.size());
  for (std::size_t k = 0; k < all.size(); ++k) all[k] = k;

  // Whole turns: the heading row is weighted by the predicted gravity-direction
  // noise (the direction noise of the means and the angle random walk of a
  // typical transition) over the heading sd, so one s^2 serves both.
  auto predicted_sigma = [&](double mnorm) {
    double acc = 0;
    for (const auto& T : pb.tr) {
      const double dur = rec.t[T.to] - rec.t[T.from];
      const double dt = dur / static_cast<double>(T.to - T.from);
      const double s_theta = white * mnorm * std::sqrt(dt * dur);
      acc += T.sigma * T.sigma + s_theta * s_theta;
    }
    return std::sqrt(acc / static_cast<double>(pb.tr.size()));
  };
  const double heading_sd = o.turn_heading_sd_deg * units::kDeg;

  Matrix3d M0;
  Vector3d b0 = b_rest;
  if (prior) {
    TriadModel pm = *prior;
    M0 = (Matrix3d::Identity() + pm.misalignment).inverse() * pm.scale_factor.cwiseInverse().asDiagonal();
    if (fit_bias) b0 = pm.bias;
  } else {
    // Isotropic scale k by a search over the peak rate of the motions, on a subset of transitions.
    std::nth_element(mags.begin(), mags.begin() + static_cast<long>(mags.size() * 0.99), mags.end());
    const double peak = std::max(mags[static_cast<std::size_t>(mags.size() * 0.99)], 1e-300);
    std::vector<std::size_t> sub;
    const std::size_t stride = std::max<std::size_t>(1, pb.tr.size() / 10);
    for (std::size_t k = 0; k < pb.tr.size(); k += stride) sub.push_back(k);
    // The candidates' costs are independent: computed side by side (one
    // ParallelFor of whole evaluations, serial inside), then compared in order.
    const unsigned search_threads = ThreadCount(0, 8, 8);
    std::vector<double> rates;
    for (double rate = 0.1; rate <= 100.0 * 1.0001; rate *= 1.2) rates.push_back(rate);
    std::vector<double> costs(rates.size());
    ParallelFor(rates.size(), search_threads, [&](std::size_t i) {
      const double kk = peak / rates[i];  // counts per rad/s
      costs[i] = Cost(pb, Matrix3d::Identity() / kk, b_rest, sub, 1);
    });
    double best = std::numeric_limits<double>::infinity(), kbest = 1;
    for (std::size_t i = 0; i < rates.size(); ++i) {
      const double kk = peak / rates[i];
      if (costs[i] < best) best = costs[i], kbest = kk;
    }
    std::array<Matrix3d, 8> signs;
    std::array<double, 8> sign_cost;
    for (int s = 0; s < 8; ++s) {
      const Vector3d sg((s & 1) ? -1 : 1, (s & 2) ? -1 : 1, (s & 4) ? -1 : 1);
      signs[s] = Matrix3d(sg.asDiagonal()) / kbest;
    }
    ParallelFor(8, search_threads, [&](std::size_t s) { sign_cost[s] = Cost(pb, signs[s], b_rest, sub, 1); });
    Matrix3d Mbest = Matrix3d::Identity() / kbest;
    double cbest = std::numeric_limits<double>::infinity();
    for (int s = 0; s < 8; ++s)
      if (sign_cost[s] < cbest) cbest = sign_cost[s], Mbest = signs[s];
    M0 = Mbest;
  }

  if (n_turns > 0) pb.w_heading = predicted_sigma(M0.diagonal().cwiseAbs().mean()) / heading_sd;
  // Levenberg-Marquardt (levenberg_marquardt.hpp) on p = [M row-major (9), B (3) if fitted].
  VectorXd p0(pb.n);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) p0(3 * i + j) = M0(i, j);
  if (fit_bias) p0.segment<3>(9) = b0;
  LeastSquaresProblem lsq;
  // The residuals at the start are those of the driver's first evaluation (at
  // p0; r does not depend on whether J is taken): kept, not integrated again.
  VectorXd r_start;
  bool first_evaluation = true;
  lsq.evaluate = [&](const VectorXd& x, VectorXd* r, MatrixXd* J) {
    Matrix3d Mx;
    Vector3d bx;
    Unpack(x, b_rest, fit_bias, &Mx, &bx);
    Evaluate(pb, Mx, bx, all, r, J);
    if (first_evaluation) r_start = *r;
    first_evaluation = false;
  };
  // Normalized step: dM_ij / max|M_ii|, dB_i · max|M_ii| (rad/s).
  lsq.step_size = [&](const VectorXd& x, const VectorXd& step) {
    Matrix3d Mx;
    Vector3d bx;
    Unpack(x, b_rest, fit_bias, &Mx, &bx);
    const double ms = Mx.diagonal().cwiseAbs().maxCoeff();
    double big_step = step.head<9>().cwiseAbs().maxCoeff() / ms;
    if (fit_bias) big_step = std::max(big_step, step.segment<3>(9).cwiseAbs().maxCoeff() * ms);
    return big_step;
  };
  lsq.jacobian_with_trial = true;  // most steps are accepted: one integration per step, not two
  LevenbergMarquardtOptions lo;
  lo.max_iterations = o.max_iterations;
  lo.step_tolerance = o.tolerance;
  lo.cost_tolerance = o.cost_tolerance;
  lo.min_damping = 1e-12;
  lo.step_name = "largest normalized step";
  const LevenbergMarquardtSummary sum = SolveLevenbergMarquardt(lsq, p0, lo);
  const VectorXd& p = sum.x;
  const VectorXd& r = sum.r;
  const MatrixXd& J = sum.J;
  const double cost = sum.cost;
  const int it = sum.iterations;
  Matrix3d M;
  Vector3d b;
  Unpack(p, b_rest, fit_bias, &M, &b);
  if (!M.allFinite() || std::abs(M.determinant()) < 1e-300) {
    TriadCalibration failed;
    failed.sensor = Sensor::kGyro;
    failed.model = "rotation-integration";
    failed.status = CalibrationStatus::kFailed;
    failed.iterations = it;
    failed.termination = sum.text;
    failed.message = "gyro rotation integration: the fitted gyro matrix is singular";
    return failed;
  }

  // Covariance s²(J^T J)^-1 (p), mapped to the reported parameters.
  const int T = static_cast<int>(pb.tr.size());
  const int dof = 2 * T + n_turns - pb.n;
  const double s2 = dof > 0 ? cost / dof : cost;
  VectorXd D = J.colwise().norm().transpose();
  for (int i = 0; i < pb.n; ++i) D(i) = D(i) > 0 ? 1.0 / D(i) : 1.0;
  const MatrixXd Jn = J * D.asDiagonal();
  const MatrixXd F = Jn.transpose() * Jn;
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(F);
  const double cond = es.eigenvalues().minCoeff() > 0 ? es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff()
                                                      : std::numeric_limits<double>::infinity();
  const MatrixXd Finv = F.completeOrthogonalDecomposition().pseudoInverse();
  const MatrixXd Cp = s2 * D.asDiagonal() * Finv * D.asDiagonal();
  MatrixXd G(12, pb.n);
  for (int i = 0; i < pb.n; ++i) {
    const double h = 1e-6 * std::max(std::abs(p(i)), i < 9 ? M.diagonal().cwiseAbs().maxCoeff() * 1e-3 : 1e-3);
    VectorXd pp = p, pm = p;
    pp(i) += h;
    pm(i) -= h;
    G.col(i) = (Reported(pp, b_rest, fit_bias) - Reported(pm, b_rest, fit_bias)) / (2 * h);
  }
  MatrixXd Cq = G * Cp * G.transpose();
  if (!fit_bias)
    for (int i = 0; i < 3; ++i) Cq(3 + i, 3 + i) = b_sd(i) * b_sd(i);
  const VectorXd q = Reported(p, b_rest, fit_bias);

  TriadCalibration c;
  c.sensor = Sensor::kGyro;
  c.model = "rotation-integration";
  c.scale_factor = q.head<3>();
  c.bias = q.segment<3>(3);
  Matrix3d E = Matrix3d::Zero(), Esd = Matrix3d::Zero();
  int k = 6;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (i != j) {
        E(i, j) = q(k);
        Esd(i, j) = std::sqrt(std::max(0.0, Cq(k, k)));
        ++k;
      }
  c.misalignment = E;
  c.misalignment_sd = Esd;
  for (int i = 0; i < 3; ++i) {
    c.scale_factor_sd(i) = std::sqrt(std::max(0.0, Cq(i, i)));
    c.bias_sd(i) = std::sqrt(std::max(0.0, Cq(3 + i, 3 + i)));
  }
  c.status = sum.converged() ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
  if (!sum.converged())
    c.message = fmt::format("gyro rotation integration: no convergence: {} (cost {:.4g}); check the intervals and the "
                            "accelerometer calibration", sum.text, cost);
  c.iterations = it;
  c.termination = sum.text;
  c.parameter_names = {"K_x", "K_y", "K_z", "B_x", "B_y", "B_z", "E_xy", "E_xz", "E_yx", "E_yz", "E_zx", "E_zy"};
  c.covariance = Cq;
  c.dilution = (Finv.diagonal().cwiseMax(0.0)).cwiseSqrt();
  c.condition_number = cond;
  // Per-transition residuals, with the white-noise prediction of their size.
  const double mnorm = M.diagonal().cwiseAbs().mean();
  double chi2 = 0;
  for (int w = 0; w < T; ++w) {
    Transition& tr = pb.tr[w];
    const double dur = rec.t[tr.to] - rec.t[tr.from];
    const double dt = dur / static_cast<double>(tr.to - tr.from);
    const double s_theta = white * mnorm * std::sqrt(dt * dur);
    const double sig = std::sqrt(tr.sigma * tr.sigma + s_theta * s_theta);
    PositionResidual pr;
    pr.label = tr.label;
    pr.norm_before = r_start.segment<3>(3 * w).norm();
    pr.norm_after = r.segment<3>(3 * w).norm();
    pr.sigma = sig * std::sqrt(2.0);
    pr.extra = std::acos(std::clamp(tr.v0.dot(tr.v1), -1.0, 1.0));
    chi2 += r.segment<3>(3 * w).squaredNorm() / (sig * sig);
    c.residuals.push_back(pr);
  }
  if (n_turns > 0) {
    // Each whole turn, calibrated: its angle about the main axis and 1-sigma
    // from the covariance of M (and B) plus the angle random walk over it.
    VectorXd rr;
    std::vector<Eigen::RowVectorXd> rows;
    Evaluate(pb, M, b, all, &rr, nullptr, &rows);
    std::size_t h = 0;
    for (int w = 0; w < T; ++w) {
      const Transition& tr = pb.tr[w];
      if (tr.whole_turns <= 0) continue;
      const Matrix3d R = Integrate(rec, tr.from, tr.to, M, pb.local_bias ? tr.b0 : b, pb.local_bias ? tr.b1 : b, false,
                                   [](const Matrix3d&, const Matrix3d&, double, const Vector3d&) {}, &tr.dbias);
      Vector3d sum = Vector3d::Zero();
      for (std::size_t j = tr.from; j < tr.to; ++j) {
        const double f = (0.5 * (rec.t[j] + rec.t[j + 1]) - rec.t[tr.from]) / (rec.t[tr.to] - rec.t[tr.from]);
        const Vector3d bj = pb.local_bias ? Vector3d(tr.b0 + f * (tr.b1 - tr.b0)) : b;
        const Vector3d dj = tr.dbias.empty() ? Vector3d::Zero() : tr.dbias[j - tr.from];
        sum += M * (0.5 * (rec.gyro[j] + rec.gyro[j + 1]) - bj - dj) * (rec.t[j + 1] - rec.t[j]);
      }
      TurnCheck tc;
      tc.label = tr.label;
      tc.whole_turns = tr.whole_turns;
      tc.axis = sum.normalized();
      const Vector3d phi = LogSO3(R);
      tc.angle_rad = tr.whole_turns * 2 * units::kPi + tc.axis.dot(phi);
      // The heading row's sensitivity maps the parameter covariance to the angle about the vertical.
      const double dur = rec.t[tr.to] - rec.t[tr.from];
      const double s_theta = white * mnorm * std::sqrt(dur * dur / static_cast<double>(tr.to - tr.from));
      const double from_fit = (rows[h] * Cp * rows[h].transpose())(0, 0);
      tc.angle_sd_rad = std::sqrt(std::max(0.0, from_fit) + s_theta * s_theta);
      ++h;
      c.turns.push_back(tc);
    }
  }
  {
    // Time offset of the gyro channel behind the accelerometers (s), at the
    // fitted map: its Jacobian column by central differences over one sample,
    // then one Gauss-Newton step with every parameter free and its marginal
    // 1-sigma (docs/rotation_integration.md#time-offset).
    std::vector<double> dts;
    for (std::size_t j = 1; j < rec.size(); j += std::max<std::size_t>(1, rec.size() / 1000)) dts.push_back(rec.t[j] - rec.t[j - 1]);
    std::nth_element(dts.begin(), dts.begin() + static_cast<long>(dts.size() / 2), dts.end());
    const double h = dts[dts.size() / 2];
    VectorXd rp, rm;
    Problem pp = pb, pm = pb;
    // The two shifts side by side, each serial inside (the same bits).
    ParallelFor(2, ThreadCount(0, 2), [&](std::size_t side) {
      Problem& ps = side == 0 ? pp : pm;
      for (std::size_t k = 0; k < pb.tr.size(); ++k)
        ps.tr[k].gyro = ShiftGyro(rec, pb.tr[k].from, pb.tr[k].to, side == 0 ? h : -h);
      Evaluate(ps, M, b, all, side == 0 ? &rp : &rm, nullptr, nullptr, 1);
    });
    const VectorXd jt = (rp - rm) / (2 * h);
    MatrixXd Ja(J.rows(), pb.n + 1);
    Ja << J, jt;
    VectorXd Da = Ja.colwise().norm().transpose();
    for (int i = 0; i < Da.size(); ++i) Da(i) = Da(i) > 0 ? 1.0 / Da(i) : 1.0;
    const MatrixXd Jan = Ja * Da.asDiagonal();
    const MatrixXd An = Jan.transpose() * Jan;
    Eigen::SelfAdjointEigenSolver<MatrixXd> ea(An);
    const double lmin = ea.eigenvalues().minCoeff(), lmax = ea.eigenvalues().maxCoeff();
    c.time_offset_s = 0.0;
    c.time_offset_sd_s = std::numeric_limits<double>::infinity();
    std::string note;
    if (jt.norm() > 0 && lmin > 1e-12 * lmax) {
      const MatrixXd Ainv = An.inverse();
      const VectorXd step = -(Da.asDiagonal() * (Ainv * (Jan.transpose() * r)));
      const double var = s2 * Da(pb.n) * Da(pb.n) * Ainv(pb.n, pb.n);
      c.time_offset_s = step(pb.n);
      c.time_offset_sd_s = std::sqrt(std::max(0.0, var));
    }
    const double z = *c.time_offset_sd_s > 0 ? std::abs(*c.time_offset_s) / *c.time_offset_sd_s : 0.0;
    const bool significant = std::isfinite(z) && z > 2.576;  // chi2(1) at 1 %
    c.model_notes.push_back(fmt::format(
        "accelerometer-gyro time offset (gyro behind) {:.3g} +- {:.3g} ms, {:.2f} sigma: {}", *c.time_offset_s * 1e3,
        *c.time_offset_sd_s * 1e3, z,
        significant ? "significant; not corrected: align the channels (shift the gyro column) and calibrate again"
                    : "left out (not significant at 1 %)"));
    if (significant)
      c.warnings.push_back(fmt::format("the gyro channel lags the accelerometers by {:.3g} +- {:.3g} ms; strapcal does "
                                       "not correct it: shift the gyro column by that much and calibrate again",
                                       *c.time_offset_s * 1e3, *c.time_offset_sd_s * 1e3));
  }
  c.chi2 = chi2;
  c.dof = dof;
  c.chi2_p_value = dof > 0 ? Chi2PValue(chi2, dof) : 1.0;
  c.model_rejected = c.chi2_p_value < 0.01;
  if (c.model_rejected)
    c.warnings.push_back(fmt::format(
        "gravity-direction residuals (rms {:.3g} deg per transition) exceed the white-noise prediction "
        "(chi2 {:.4g} for {} dof): unmodelled errors (bias drift, g-sensitivity, scale nonlinearity, timing); the "
        "covariance uses the observed scatter",
        std::sqrt(cost / T) / units::kDeg, chi2, dof));
  if (T < 2 * pb.n)
    c.warnings.push_back(fmt::format("only {} transitions for {} parameters; add poses for a better-determined fit", T, pb.n));
  return c;
}

}  // namespace strapcal
