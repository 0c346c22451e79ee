#include "strapcal/norm_calibration.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>

#include "strapcal/error.hpp"
#include "strapcal/levenberg_marquardt.hpp"
#include "strapcal/mean_covariance.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/rest_error_floor.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

// ---------------------------------------------------------------------------
// Enum, options, chi-square
// ---------------------------------------------------------------------------
const char* ToString(NormModel m) {
  switch (m) {
    case NormModel::kM6: return "m6";
    case NormModel::kM9: return "m9";
    case NormModel::kM12q: return "m12q";
  }
  return "?";
}

NormModel ParseNormModel(const std::string& s) {
  if (s == "m6") return NormModel::kM6;
  if (s == "m9") return NormModel::kM9;
  if (s == "m12q") return NormModel::kM12q;
  throw UsageError(fmt::format("unknown norm model \"{}\"; expected m6, m9 or m12q", s));
}

int ParameterCount(NormModel m) {
  switch (m) {
    case NormModel::kM6: return 6;
    case NormModel::kM9: return 9;
    case NormModel::kM12q: return 12;
  }
  return 0;
}

std::string NormOptions::Validate() const {
  if (max_iterations < 0)
    return fmt::format("invalid option: max_iterations = {} (1); expected >= 0 (0 = method default)", max_iterations);
  if (!(tolerance > 0) || !std::isfinite(tolerance))
    return fmt::format("invalid option: tolerance = {} (1); expected > 0", tolerance);
  if (!(cost_tolerance >= 0) || !std::isfinite(cost_tolerance))
    return fmt::format("invalid option: cost_tolerance = {} (1); expected >= 0", cost_tolerance);
  if (!(max_dilution > 0))
    return fmt::format("invalid option: max_dilution = {} (1); expected > 0", max_dilution);
  if (!(max_condition > 1))
    return fmt::format("invalid option: max_condition = {} (1); expected > 1", max_condition);
  if (!(max_gyro_noise_ratio > 0))
    return fmt::format("invalid option: max_gyro_noise_ratio = {} (1); expected > 0", max_gyro_noise_ratio);
  if (std::abs(latitude_deg) > 90)
    return fmt::format("invalid option: latitude_deg = {} (deg); expected -90 to 90, or NaN (unknown)", latitude_deg);
  return error_floor.Validate();
}


namespace {

using Eigen::MatrixXd;
using Eigen::Vector3d;
using Eigen::VectorXd;
using Mat3X = Eigen::Matrix<double, 3, Eigen::Dynamic>;

const char kAxis[3] = {'x', 'y', 'z'};
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

// ---------------------------------------------------------------------------
// The problem: data, base (prior) values, residual and Jacobian.
// ---------------------------------------------------------------------------
struct Problem {
  std::string method;          // for messages: "norm-lm", "norm-iterative", "tilt-aided"
  Sensor sensor = Sensor::kAccel;
  NormModel model = NormModel::kM6;
  int n = 6;
  double R = 1;                // reference magnitude (unit)
  std::vector<std::string> labels;
  std::vector<Vector3d> y;     // counts
  std::vector<Vector3d> sem;   // counts
  // Base point (theta = 0).
  Vector3d K0, B0, a0 = Vector3d::Zero(), q0 = Vector3d::Zero();
  // Tilt-aided.
  bool tilt = false;
  std::vector<Vector3d> v;     // body vertical per position
  double ref1 = 0, ref2 = 0;   // Omega sin(lat), Omega cos(lat)
  // Residual sigmas (unit), one per residual; have_noise false when no SEM.
  std::vector<double> sigma;
  bool have_noise = false;
  // Correlated positions (NormOptions::mean_covariance): the covariance of the
  // residuals (unit², m x m) at the base point, and each axis's P x P of the means.
  std::array<MatrixXd, 3> mean_cov;
  MatrixXd residual_cov;
  bool correlated() const { return residual_cov.size() > 0; }
  // Spread of the accelerometers' K2 a prior gives (1/(m/s^2)) when the model
  // leaves K2 out: its effect is added to σ (ConsiderSecondOrder).
  Vector3d k2_sd = Vector3d::Zero();
  // Spread of each misalignment angle a prior gives (rad) when the model leaves
  // the misalignment out (m6): carried likewise, with its mean (§15.9 (64)-(65)).
  Eigen::Matrix3d mis_sd = Eigen::Matrix3d::Zero();

  int residuals_per_position() const { return tilt ? 2 : 1; }
  int m() const { return static_cast<int>(y.size()) * residuals_per_position(); }
};

struct Abs {
  Vector3d s, b, a, q;
};

Abs Absolute(const Problem& pb, const VectorXd& th) {
  Abs p;
  p.s = pb.K0.cwiseInverse().cwiseProduct(Vector3d::Ones() + th.segment<3>(0));
  p.b = pb.B0 + pb.R * pb.K0.cwiseProduct(th.segment<3>(3));
  p.a = pb.a0;
  p.q = pb.q0;
  if (pb.n >= 9) p.a += th.segment<3>(6);
  if (pb.n >= 12) p.q += th.segment<3>(9) / pb.R;
  return p;
}

Eigen::Matrix3d TMatrix(const Vector3d& a) {
  Eigen::Matrix3d T;
  T << 1, -a(0), a(1), 0, 1, -a(2), 0, 0, 1;
  return T;
}

// u_hat for output y, and (optionally) d u_hat / d theta (3 x n).
Vector3d MapPoint(const Problem& pb, const Abs& p, const Vector3d& y, Mat3X* du) {
  Vector3d x, dxdxl = Vector3d::Ones(), dxdq = Vector3d::Zero();
  const Vector3d yc = y - p.b;
  const Vector3d xl = p.s.cwiseProduct(yc);
  for (int i = 0; i < 3; ++i) {
    if (pb.n >= 12 && p.q(i) != 0) {
      const double disc = 1 + 4 * p.q(i) * xl(i);
      x(i) = disc > 0 ? 2 * xl(i) / (1 + std::sqrt(disc)) : kNaN;
      dxdxl(i) = 1 / (1 + 2 * p.q(i) * x(i));
      dxdq(i) = -x(i) * x(i) * dxdxl(i);
    } else {
      x(i) = xl(i);
      dxdq(i) = -x(i) * x(i);
    }
  }
  const Eigen::Matrix3d T = TMatrix(p.a);
  const Vector3d u = T * x;
  if (du) {
    du->setZero(3, pb.n);
    for (int i = 0; i < 3; ++i) {
      const double dk = dxdxl(i) * yc(i) / pb.K0(i);       // dx_i/dkappa_i
      const double db = -dxdxl(i) * p.s(i) * pb.R * pb.K0(i);  // dx_i/dbeta_i
      du->col(i) = T.col(i) * dk;
      du->col(3 + i) = T.col(i) * db;
      if (pb.n >= 12) du->col(9 + i) = T.col(i) * (dxdq(i) / pb.R);
    }
    if (pb.n >= 9) {
      (*du)(0, 6) = -x(1);  // a_yz
      (*du)(0, 7) = x(2);   // a_zy
      (*du)(1, 8) = -x(2);  // a_zx
    }
  }
  return u;
}

// Unweighted residuals (unit) and Jacobian wrt the normalized parameters.
void Residuals(const Problem& pb, const VectorXd& th, VectorXd* r, MatrixXd* J) {
  const Abs p = Absolute(pb, th);
  const int P = static_cast<int>(pb.y.size());
  r->resize(pb.m());
  if (J) J->resize(pb.m(), pb.n);
  Mat3X du(3, pb.n);
  for (int k = 0; k < P; ++k) {
    const Vector3d u = MapPoint(pb, p, pb.y[k], J ? &du : nullptr);
    if (!pb.tilt) {
      const double nu = u.norm();
      (*r)(k) = nu - pb.R;
      if (J) J->row(k) = (u / nu).transpose() * du;
    } else {
      const Vector3d& v = pb.v[k];
      const double vu = v.dot(u);
      const Vector3d h = u - vu * v;
      const double nh = h.norm();
      (*r)(2 * k) = vu - pb.ref1;
      (*r)(2 * k + 1) = nh - pb.ref2;
      if (J) {
        J->row(2 * k) = v.transpose() * du;
        const Eigen::Matrix3d Ph = Eigen::Matrix3d::Identity() - v * v.transpose();
        J->row(2 * k + 1) = (h / nh).transpose() * Ph * du;
      }
    }
  }
}

VectorXd Weights(const Problem& pb) {
  VectorXd w(pb.m());
  for (int i = 0; i < pb.m(); ++i) w(i) = pb.have_noise ? 1.0 / pb.sigma[i] : 1.0;
  return w;
}

std::vector<std::string> NormalizedNames(int n) {
  std::vector<std::string> out;
  for (int i = 0; i < 3; ++i) out.push_back(std::string("kappa_") + kAxis[i]);
  for (int i = 0; i < 3; ++i) out.push_back(std::string("beta_") + kAxis[i]);
  if (n >= 9) {
    out.push_back("a_yz");
    out.push_back("a_zy");
    out.push_back("a_zx");
  }
  if (n >= 12)
    for (int i = 0; i < 3; ++i) out.push_back(std::string("q_") + kAxis[i]);
  return out;
}

std::string HumanName(int k) {
  static const char* mis[3] = {"misalignment E_xy", "misalignment E_xz", "misalignment E_yz"};
  if (k < 3) return std::string("scale factor ") + kAxis[k];
  if (k < 6) return std::string("bias ") + kAxis[k - 3];
  if (k < 9) return mis[k - 6];
  return std::string("quadratic ") + kAxis[k - 9];
}

std::string JoinAnd(const std::vector<std::string>& v) {
  std::string s;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (i > 0) s += (i + 1 == v.size()) ? " and " : ", ";
    s += v[i];
  }
  return s;
}

// ---------------------------------------------------------------------------
// Input checks and problem set-up
// ---------------------------------------------------------------------------
void CheckOptions(const NormOptions& o) {
  const std::string msg = o.Validate();
  if (!msg.empty()) throw UsageError(msg);
}

void CheckPrior(const std::string& method, Sensor sensor, const TriadModel& prior) {
  for (int i = 0; i < 3; ++i) {
    const double k = prior.scale_factor(i);
    if (!std::isfinite(k) || k == 0)
      throw Error(fmt::format(
          "{}: prior {} scale factor {} = {} (counts per {}); expected a finite non-zero value "
          "whose sign is that of the sensor (the norm cannot see the sign)",
          method, ToString(sensor), kAxis[i], k, InputUnit(sensor)));
    if (!std::isfinite(prior.bias(i)))
      throw Error(fmt::format("{}: prior {} bias {} = {} (counts); expected a finite value", method,
                              ToString(sensor), kAxis[i], prior.bias(i)));
  }
  if (!prior.misalignment.allFinite() || !prior.second_order.allFinite())
    throw Error(fmt::format("{}: prior {} misalignment or second-order term is not finite", method,
                            ToString(sensor)));
}

void CheckReference(const std::string& method, Sensor sensor, double R) {
  if (!std::isfinite(R) || !(R > 0))
    throw Error(fmt::format(
        "{}: reference = {} ({}); expected a finite value > 0 (g for accelerometers, Omega for gyros)",
        method, R, InputUnit(sensor)));
}

void CheckMeans(const std::string& method, Sensor sensor, const std::vector<PositionMean>& positions) {
  for (std::size_t k = 0; k < positions.size(); ++k) {
    const PositionMean& pm = positions[k];
    const Vector3d& y = sensor == Sensor::kGyro ? pm.gyro : pm.accel;
    const Vector3d& sem = sensor == Sensor::kGyro ? pm.gyro_sem : pm.accel_sem;
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(y(i)))
        throw Error(fmt::format("{}: position {} \"{}\": {} mean {} = {} (counts); expected a finite number",
                                method, k + 1, pm.label, ToString(sensor), kAxis[i], y(i)));
      if (!std::isfinite(sem(i)) || sem(i) < 0)
        throw Error(fmt::format(
            "{}: position {} \"{}\": {} standard error {} = {} (counts); expected a finite value >= 0",
            method, k + 1, pm.label, ToString(sensor), kAxis[i], sem(i)));
    }
  }
}

Problem MakeProblem(const std::string& method, Sensor sensor, const std::vector<PositionMean>& positions,
                    double R, const TriadModel& prior, NormModel model) {
  CheckReference(method, sensor, R);
  CheckPrior(method, sensor, prior);
  CheckMeans(method, sensor, positions);
  CheckInputMagnitude(method, sensor, positions, R, prior);
  Problem pb;
  pb.method = method;
  pb.sensor = sensor;
  pb.model = model;
  pb.n = ParameterCount(model);
  pb.R = R;
  for (const PositionMean& pm : positions) {
    pb.labels.push_back(pm.label);
    pb.y.push_back(sensor == Sensor::kGyro ? pm.gyro : pm.accel);
    pb.sem.push_back(sensor == Sensor::kGyro ? pm.gyro_sem : pm.accel_sem);
  }
  if (model == NormModel::kM6) {
    pb.K0 = prior.scale_factor;
    pb.B0 = prior.bias;
  } else {
    const TriadModel tri = TriangularEquivalent(prior);
    pb.K0 = tri.scale_factor;
    pb.B0 = tri.bias;
    const Eigen::Matrix3d T = (Eigen::Matrix3d::Identity() + tri.misalignment).inverse();
    pb.a0 = Vector3d(-T(0, 1), T(0, 2), -T(1, 2));
    if (model == NormModel::kM12q) pb.q0 = prior.second_order;
  }
  if (sensor == Sensor::kAccel && model != NormModel::kM12q && prior.second_order_sd.allFinite())
    pb.k2_sd = prior.second_order_sd.cwiseAbs();
  if (pb.n < 9 && prior.misalignment_sd.allFinite()) {
    pb.mis_sd = prior.misalignment_sd.cwiseAbs();
    pb.mis_sd.diagonal().setZero();
  }
  return pb;
}

// Sigma of each residual (unit) from the SEMs projected on the measured
// directions at the base point.
void SetSigmas(Problem* pb) {
  const Abs p = Absolute(*pb, VectorXd::Zero(pb->n));
  pb->have_noise = true;
  pb->sigma.clear();
  for (std::size_t k = 0; k < pb->y.size(); ++k) {
    const Vector3d var = pb->sem[k].cwiseQuotient(pb->K0.cwiseAbs()).cwiseAbs2();
    const Vector3d u = MapPoint(*pb, p, pb->y[k], nullptr);
    auto proj = [&](const Vector3d& d) { return std::sqrt(d.cwiseAbs2().dot(var)); };
    if (!pb->tilt) {
      pb->sigma.push_back(proj(u.normalized()));
    } else {
      const Vector3d& v = pb->v[k];
      pb->sigma.push_back(proj(v));
      pb->sigma.push_back(proj((u - v.dot(u) * v).normalized()));
    }
  }
  for (double s : pb->sigma)
    if (!(s > 0) || !std::isfinite(s)) pb->have_noise = false;
}

// Residual covariance from the covariance of the means, linearized at the base
// point: residual j of position p along direction g_j (unit per count through
// 1/K0) has Cov(r_j, r_l) = sum_i g_j,i g_l,i C_i(p, q) / K0_i² (docs/theory.md (54)).
void SetCovariance(Problem* pb, const NormOptions& o) {
  if (o.mean_covariance[0].size() == 0 && o.mean_covariance[1].size() == 0 && o.mean_covariance[2].size() == 0) return;
  CheckMeanCovariance(pb->method, pb->sensor, o.mean_covariance, pb->y.size());
  pb->mean_cov = o.mean_covariance;
  const Abs p = Absolute(*pb, VectorXd::Zero(pb->n));
  const int rpp = pb->residuals_per_position(), m = pb->m();
  std::vector<Vector3d> g(m);
  std::vector<int> pos(m);
  for (std::size_t k = 0; k < pb->y.size(); ++k) {
    const Vector3d u = MapPoint(*pb, p, pb->y[k], nullptr);
    if (!pb->tilt) {
      g[k] = u.normalized();
    } else {
      const Vector3d& v = pb->v[k];
      g[2 * k] = v;
      g[2 * k + 1] = (u - v.dot(u) * v).normalized();
    }
    for (int r = 0; r < rpp; ++r) pos[rpp * k + r] = static_cast<int>(k);
  }
  pb->residual_cov.resize(m, m);
  for (int j = 0; j < m; ++j)
    for (int l = 0; l < m; ++l) {
      double c = 0;
      for (int i = 0; i < 3; ++i) c += g[j](i) * g[l](i) * pb->mean_cov[i](pos[j], pos[l]) / (pb->K0(i) * pb->K0(i));
      pb->residual_cov(j, l) = c;
    }
  pb->sigma.clear();
  pb->have_noise = true;
  for (int j = 0; j < m; ++j) pb->sigma.push_back(std::sqrt(pb->residual_cov(j, j)));
}

void CheckCount(const Problem& pb) {
  const int P = static_cast<int>(pb.y.size());
  if (!pb.tilt && P < pb.n)
    throw Error(fmt::format(
        "{}: {} positions for the {} parameters of model {} ({}); need at least {} positions", pb.method, P,
        pb.n, ToString(pb.model), ToString(pb.sensor), pb.n));
  if (pb.tilt && 2 * P < pb.n)
    throw Error(fmt::format(
        "{}: {} positions give {} equations for the {} parameters of model {} (gyro); need at least {} positions",
        pb.method, P, 2 * P, pb.n, ToString(pb.model), (pb.n + 1) / 2));
}

// ---------------------------------------------------------------------------
// Design analysis
// ---------------------------------------------------------------------------
DesignAnalysis Analyze(const Problem& pb, const NormOptions& o) {
  DesignAnalysis d;
  d.n_parameters = pb.n;
  d.parameter_names = NormalizedNames(pb.n);
  VectorXd r;
  MatrixXd J;
  Residuals(pb, VectorXd::Zero(pb.n), &r, &J);
  J /= pb.R;
  d.fisher = J.transpose() * J;
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(d.fisher);
  const VectorXd ev = es.eigenvalues();  // ascending
  const MatrixXd V = es.eigenvectors();
  const double emax = ev(pb.n - 1);
  const double tiny = emax * 1e-14;
  d.rank = 0;
  for (int i = 0; i < pb.n; ++i)
    if (ev(i) > emax / o.max_condition) ++d.rank;
  d.condition_number = ev(0) > tiny ? emax / ev(0) : kInf;
  d.dilution = VectorXd::Zero(pb.n);
  for (int k = 0; k < pb.n; ++k) {
    double s = 0;
    for (int i = 0; i < pb.n; ++i) {
      if (ev(i) > tiny) {
        s += V(k, i) * V(k, i) / ev(i);
      } else if (std::abs(V(k, i)) > 1e-6) {
        s = kInf;
        break;
      }
    }
    d.dilution(k) = std::sqrt(s);
  }
  d.singular = d.rank < pb.n;
  for (int k = 0; k < pb.n; ++k)
    if (!(d.dilution(k) <= o.max_dilution)) d.weak = true;
  if (!d.singular && !d.weak) return d;

  // Name what cannot be seen: eigenvectors of the weak directions.
  const double cut = d.singular ? emax / o.max_condition : 1.0 / (o.max_dilution * o.max_dilution);
  std::vector<std::string> groups;
  std::vector<int> involved(pb.n, 0);
  for (int i = 0; i < pb.n; ++i) {
    if (ev(i) > cut) continue;
    const VectorXd vi = V.col(i);
    const double vmax = vi.cwiseAbs().maxCoeff();
    std::vector<std::string> names;
    for (int k = 0; k < pb.n; ++k)
      if (std::abs(vi(k)) >= 0.3 * vmax) {
        names.push_back(HumanName(k));
        involved[k] = 1;
      }
    std::string g = std::string(ToString(pb.sensor)) + " " + JoinAnd(names);
    if (d.singular)
      g += names.size() > 1 ? " cannot be separated" : " cannot be seen";
    else
      g += fmt::format(" {} poorly separated (dilution of that combination {:.3g})", names.size() > 1 ? "are" : "is",
                       1.0 / std::sqrt(std::max(ev(i), 1e-300)));
    groups.push_back(g);
  }
  // Advice: which axes lack positive or negative reference.
  const Abs p = Absolute(pb, VectorXd::Zero(pb.n));
  std::vector<std::string> advice, gyro_axes;
  for (int i = 0; i < 3; ++i) {
    if (!(involved[i] || involved[3 + i] || (pb.n >= 12 && involved[9 + i]))) continue;
    double mx = -2, mn = 2;
    for (const Vector3d& y : pb.y) {
      const Vector3d u = MapPoint(pb, p, y, nullptr).normalized();
      mx = std::max(mx, u(i));
      mn = std::min(mn, u(i));
    }
    if (pb.sensor == Sensor::kAccel) {
      if (mn > -0.5 && mx > 0.5)
        advice.push_back(fmt::format("with the {} axis down (e.g. {}) as well as up", kAxis[i], AxisUpLetters(i, false)));
      else if (mx < 0.5 && mn < -0.5)
        advice.push_back(fmt::format("with the {} axis up (e.g. {}) as well as down", kAxis[i], AxisUpLetters(i, true)));
      else
        advice.push_back(fmt::format("with the {} axis up (e.g. {}) and down (e.g. {})", kAxis[i], AxisUpLetters(i, true),
                                     AxisUpLetters(i, false)));
    } else {
      gyro_axes.push_back(std::string(1, kAxis[i]));
    }
  }
  if (!gyro_axes.empty())
    advice.insert(advice.begin(),
                  fmt::format("with the {} {} along the Earth's axis and opposite to it", JoinAnd(gyro_axes),
                              gyro_axes.size() > 1 ? "axes" : "axis"));
  if (pb.n >= 9 && (involved[6] || involved[7] || involved[8]))
    advice.push_back("tilted by 45 deg about a horizontal axis so that pairs of axes sense the reference together");
  if (pb.n >= 12 && (involved[9] || involved[10] || involved[11]))
    advice.push_back("at intermediate tilts, so that the quadratic term differs from a bias");
  std::string head = fmt::format("{}: {} {} design ({} positions, model {}, rank {} of {}", pb.method,
                                 d.singular ? "singular" : "weak", ToString(pb.sensor), pb.y.size(),
                                 ToString(pb.model), d.rank, pb.n);
  head += "): ";
  if (!d.singular) {
    std::vector<std::string> over;
    for (int k = 0; k < pb.n; ++k)
      if (!(d.dilution(k) <= o.max_dilution)) over.push_back(fmt::format("{} {:.3g}", HumanName(k), d.dilution(k)));
    head += fmt::format("dilution of {} {} max_dilution {:.3g}; ", JoinAnd(over), over.size() > 1 ? "exceed" : "exceeds",
                        o.max_dilution);
  }
  std::string msg = head;
  for (std::size_t i = 0; i < groups.size(); ++i) msg += (i ? "; " : "") + groups[i];
  msg += ". Add positions " + JoinAnd(advice) + ".";
  if (pb.sensor == Sensor::kGyro && !pb.tilt) msg += " For gyros prefer the tilt-aided method.";
  msg += " Use --accept-weak-design to solve anyway.";
  d.message = msg;
  return d;
}

// False when the design is refused: `out` then holds the status and the message.
bool ApplyDesign(const Problem& pb, const DesignAnalysis& d, const NormOptions& o, TriadCalibration* out) {
  out->sensor = pb.sensor;
  out->model = ToString(pb.model);
  out->dilution = d.dilution;
  out->condition_number = d.condition_number;
  if (d.message.empty()) return true;
  if (!o.accept_weak_design) {
    out->status = CalibrationStatus::kRefusedWeakDesign;
    out->message = d.message;
    return false;
  }
  out->warnings.push_back("accepted weak design: " + d.message);
  return true;
}

// Sign rule of the norm methods: a scale factor's sign comes from the prior.
// Where the positions carry commanded attitudes, a calibrated axis must read
// with them, not against them (slope of calibrated on commanded input ~ +1);
// a mirrored axis (slope ~ -1) means the prior's sign is wrong. `ref_enu` is
// the reference in ENU (specific force up, or Earth rate). Empty when fine.
std::string SignCheck(const TriadCalibration& c, const std::vector<PositionMean>& pos, const Vector3d& ref_enu) {
  for (const auto& p : pos)
    if (!p.c_b_n) return "";
  TriadModel m;
  m.scale_factor = c.scale_factor;
  m.bias = c.bias;
  if (c.misalignment) m.misalignment = *c.misalignment;
  const bool gyro = c.sensor == Sensor::kGyro;
  Vector3d num = Vector3d::Zero(), den = Vector3d::Zero();
  for (const auto& p : pos) {
    const Vector3d cmd = p.c_b_n->transpose() * ref_enu;
    const Vector3d u = m.Input(gyro ? p.gyro : p.accel);
    num += u.cwiseProduct(cmd);
    den += cmd.cwiseAbs2();
  }
  std::string axes;
  for (int i = 0; i < 3; ++i)
    if (den(i) > 0.1 * ref_enu.squaredNorm() && num(i) / den(i) < -0.5)
      axes += fmt::format("{}{} (slope {:.3g})", axes.empty() ? "" : ", ", kAxis[i], num(i) / den(i));
  if (axes.empty()) return "";
  return fmt::format("{} scale factor sign: axis {} reads against the session's commanded attitudes; a norm "
                     "method takes each sign from the prior, so the prior's sign is wrong (or the session's "
                     "attitudes are); flip it in --prior or in the session's nominal values",
                     ToString(c.sensor), axes);
}

// The reference in ENU for the sign check: nullopt when unknown (gyros without latitude).
std::optional<Vector3d> ReferenceEnu(Sensor sensor, double R, double latitude_deg) {
  if (sensor == Sensor::kAccel) return Vector3d(0, 0, R);
  if (!std::isfinite(latitude_deg)) return std::nullopt;
  const double lat = latitude_deg * units::kDeg;
  return Vector3d(0, R * std::cos(lat), R * std::sin(lat));
}

void ApplySignCheck(const std::vector<PositionMean>& pos, const std::optional<Vector3d>& ref, TriadCalibration* out) {
  if (!ref || !out->converged()) return;
  if (std::string m = SignCheck(*out, pos, *ref); !m.empty()) {
    out->status = CalibrationStatus::kFailedCheck;
    out->message = std::move(m);
  }
}

// ---------------------------------------------------------------------------
// Result assembly
// ---------------------------------------------------------------------------
MatrixXd SafeInverse(const MatrixXd& H, bool* singular) {
  Eigen::SelfAdjointEigenSolver<MatrixXd> es(H);
  const VectorXd ev = es.eigenvalues();
  const double emax = std::max(ev.maxCoeff(), 1e-300);
  VectorXd inv(ev.size());
  *singular = false;
  for (int i = 0; i < ev.size(); ++i) {
    if (ev(i) > emax * 1e-15) {
      inv(i) = 1 / ev(i);
    } else {
      inv(i) = 0;
      *singular = true;
    }
  }
  return es.eigenvectors() * inv.asDiagonal() * es.eigenvectors().transpose();
}

std::vector<std::string> ReportedNames(int n) {
  std::vector<std::string> out;
  for (int i = 0; i < 3; ++i) out.push_back(std::string("K_") + kAxis[i]);
  for (int i = 0; i < 3; ++i) out.push_back(std::string("B_") + kAxis[i]);
  if (n >= 9) {
    out.push_back("E_xy");
    out.push_back("E_xz");
    out.push_back("E_yz");
  }
  if (n >= 12)
    for (int i = 0; i < 3; ++i) out.push_back(std::string("K2_") + kAxis[i]);
  return out;
}

void ChiSquare(double chi2, int dof, bool have_noise, TriadCalibration* out) {
  out->dof = dof;
  if (!have_noise) {
    out->chi2 = 0;
    out->chi2_p_value = 1;
    out->model_rejected = false;
    out->warnings.push_back(
        "no standard errors of the means were given: residuals are unweighted and the chi2 model check is not available");
    return;
  }
  out->chi2 = chi2;
  out->chi2_p_value = Chi2PValue(chi2, dof);
  out->model_rejected = dof > 0 && out->chi2_p_value < 0.01;
  if (out->model_rejected)
    out->warnings.push_back(fmt::format(
        "model {} rejected: chi2 = {:.4g} with {} degrees of freedom (p = {:.3g} < 0.01); unmodelled errors "
        "({}) or noise larger than the standard errors say",
        out->model, chi2, dof, out->chi2_p_value,
        out->model == "m6"   ? "e.g. non-orthogonality: try m9"
        : out->model == "m9" ? "e.g. a second-order term: try m12q, or drift between positions"
                             : "e.g. drift between positions, or misalignment between gyro and accelerometer triads"));
}

void NoiseWarning(const Problem& pb, const NormOptions& o, TriadCalibration* out) {
  if (pb.sensor != Sensor::kGyro || !pb.have_noise) return;
  double worst = 0;
  std::size_t at = 0;
  for (std::size_t i = 0; i < pb.sigma.size(); ++i)
    if (pb.sigma[i] > worst) {
      worst = pb.sigma[i];
      at = i / pb.residuals_per_position();
    }
  const double ratio = worst / pb.R;
  if (ratio > o.max_gyro_noise_ratio)
    out->warnings.push_back(fmt::format(
        "gyro noise sigma_eff/Omega = {:.3g} > {:.3g} (position {} \"{}\"): the norm method is biased or fails "
        "at this noise level (docs/theory.md §6.5); calibrate these gyros on a rate table",
        ratio, o.max_gyro_noise_ratio, at + 1, pb.labels[at]));
}

// Fills the estimate, its covariance and residuals from normalized theta.
// `estimate`: the normalized θ reported (default th, the fit's, where the residuals are).
void Finish(const Problem& pb, const VectorXd& fit, const MatrixXd& cov_th, TriadCalibration* out,
            const VectorXd& estimate = VectorXd()) {
  const VectorXd& th = estimate.size() ? estimate : fit;
  const Abs p = Absolute(pb, th);
  out->sensor = pb.sensor;
  out->model = ToString(pb.model);
  out->scale_factor = p.s.cwiseInverse();
  out->bias = p.b;
  out->parameter_names = ReportedNames(pb.n);
  // d reported / d theta.
  MatrixXd G = MatrixXd::Zero(pb.n, pb.n);
  for (int i = 0; i < 3; ++i) {
    G(i, i) = -out->scale_factor(i) / (1 + th(i));
    G(3 + i, 3 + i) = pb.R * pb.K0(i);
  }
  if (pb.n >= 9) {
    const double pp = p.a(0), rr = p.a(1), tt = p.a(2);
    G(6, 6) = 1;               // E_xy = p
    G(7, 6) = tt;              // E_xz = p t - r
    G(7, 7) = -1;
    G(7, 8) = pp;
    G(8, 8) = 1;               // E_yz = t
    Eigen::Matrix3d E = Eigen::Matrix3d::Zero();
    E(0, 1) = pp;
    E(0, 2) = pp * tt - rr;
    E(1, 2) = tt;
    out->misalignment = E;
  }
  if (pb.n >= 12) {
    for (int i = 0; i < 3; ++i) G(9 + i, 9 + i) = 1 / pb.R;
    out->second_order = p.q;
  }
  out->covariance = G * cov_th * G.transpose();
  const VectorXd sd = out->covariance.diagonal().cwiseMax(0).cwiseSqrt();
  out->scale_factor_sd = sd.segment<3>(0);
  out->bias_sd = sd.segment<3>(3);
  if (pb.n >= 9) {
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    S(0, 1) = sd(6);
    S(0, 2) = sd(7);
    S(1, 2) = sd(8);
    out->misalignment_sd = S;
  }
  if (pb.n >= 12) out->second_order_sd = sd.segment<3>(9);

  VectorXd r0, r1;
  Residuals(pb, VectorXd::Zero(pb.n), &r0, nullptr);
  Residuals(pb, fit, &r1, nullptr);
  out->residuals.clear();
  const int rpp = pb.residuals_per_position();
  for (std::size_t k = 0; k < pb.y.size(); ++k) {
    PositionResidual pr;
    pr.label = pb.labels[k];
    pr.norm_before = r0(rpp * k);
    pr.norm_after = r1(rpp * k);
    pr.sigma = pb.have_noise ? pb.sigma[rpp * k] : 0;
    if (pb.tilt) pr.extra = r1(rpp * k + 1);
    out->residuals.push_back(pr);
  }
}

double Rms(const VectorXd& r) { return r.size() ? std::sqrt(r.squaredNorm() / r.size()) : 0; }

// The terms the model leaves out, carried in σ (docs/theory.md §15.9): each
// unseen term a (K2_i of spread k2_sd, misalignment angle E_rc of spread
// mis_sd) changes the means by δy_a per unit of its spread; the fit moves by
// S(δ) = −H⁻¹ Jwᵀ W (r(y + δ) − r(y)) (`whiten` is W, the fit's weighting).
// With s± = S(±δ_a): the first-order part d_a = (s₊ − s₋)/2, the mean
// m_a = (s₊ + s₋)/2 (a term whose first order vanishes, as E on axis-aligned
// rests, moves the fit by its square: a mean), and for two terms
// h_ab = (s₊₊ − s₊₋ − s₋₊ + s₋₋)/4. The error has mean Σ m_a and covariance
// Σ (d_a d_aᵀ + 2 m_a m_aᵀ) + Σ_{a<b} h_ab h_abᵀ: exact for an error quadratic
// in independent Gaussian terms ((60), (64)-(65)). d_a is taken at the data,
// which hold the unit's own misalignment: where the first order at E = 0
// vanishes, d_a is that misalignment's second order seen as a first order,
// so d_a is kept only where it exceeds 5 times what the second order makes it
// (|d_a|² > 25 (4 m_a² + Σ_b h_ab²)): beyond the tail of the unit's own angles.
struct Unmodelled {
  MatrixXd cov;   // normalized θ
  VectorXd mean;  // normalized θ: subtracted from the estimate
};

Unmodelled ConsiderUnmodelled(const Problem& pb, const VectorXd& th, const MatrixXd& Jw, const MatrixXd& Hinv,
                              const std::function<VectorXd(const VectorXd&)>& whiten) {
  Unmodelled out{MatrixXd::Zero(pb.n, pb.n), VectorXd::Zero(pb.n)};
  const Abs p = Absolute(pb, th);
  const std::size_t P = pb.y.size();
  std::vector<std::vector<Vector3d>> dy;  // δy_a (counts) per position, one spread of term a
  for (int i = 0; i < 3; ++i) {
    if (!(pb.k2_sd(i) > 0)) continue;
    std::vector<Vector3d> d(P, Vector3d::Zero());
    for (std::size_t k = 0; k < P; ++k) {
      const double f = p.s(i) * (pb.y[k](i) - p.b(i));  // specific force on axis i (m/s^2)
      d[k](i) = pb.k2_sd(i) * f * f / p.s(i);          // K_i K2_i f_i² (counts), K_i = 1/s_i
    }
    dy.push_back(d);
  }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      if (r == c || !(pb.mis_sd(r, c) > 0)) continue;
      std::vector<Vector3d> d(P, Vector3d::Zero());
      for (std::size_t k = 0; k < P; ++k) {
        const Vector3d u = MapPoint(pb, p, pb.y[k], nullptr);  // the input the fit sees (unit)
        d[k](r) = pb.mis_sd(r, c) * u(c) / p.s(r);             // K_r E_rc u_c (counts)
      }
      dy.push_back(d);
    }
  const int T = static_cast<int>(dy.size());
  if (T == 0) return out;
  VectorXd r0;
  Residuals(pb, th, &r0, nullptr);
  auto shift = [&](int a, double ca, int b, double cb) -> VectorXd {
    Problem q = pb;
    for (std::size_t k = 0; k < P; ++k) {
      q.y[k] += ca * dy[a][k];
      if (b >= 0) q.y[k] += cb * dy[b][k];
    }
    VectorXd r1;
    Residuals(q, th, &r1, nullptr);
    return -Hinv * (Jw.transpose() * whiten(r1 - r0));
  };
  std::vector<VectorXd> d(T), m(T);
  for (int a = 0; a < T; ++a) {
    const VectorXd sp = shift(a, 1, -1, 0), sm = shift(a, -1, -1, 0);
    d[a] = (sp - sm) / 2;
    m[a] = (sp + sm) / 2;
  }
  std::vector<double> second(T, 0.0);  // Σ_b σ_a² σ_b² |H_ab|²: what the second order puts into d_a
  for (int a = 0; a < T; ++a) {
    second[a] += 4 * m[a].squaredNorm();
    for (int b = a + 1; b < T; ++b) {
      const VectorXd h = (shift(a, 1, b, 1) - shift(a, 1, b, -1) - shift(a, -1, b, 1) + shift(a, -1, b, -1)) / 4;
      out.cov += h * h.transpose();
      second[a] += h.squaredNorm();
      second[b] += h.squaredNorm();
    }
  }
  for (int a = 0; a < T; ++a) {
    if (d[a].squaredNorm() > 25 * second[a]) out.cov += d[a] * d[a].transpose();
    out.cov += 2 * m[a] * m[a].transpose();
    out.mean += m[a];
  }
  return out;
}

// Levenberg-Marquardt with Marquardt scaling, docs/theory.md §4.3.
// The one driver (levenberg_marquardt.hpp), on the normalized parameters.
TriadCalibration SolveLM(Problem& pb, const NormOptions& o) {
  TriadCalibration out;
  out.sensor = pb.sensor;
  out.model = ToString(pb.model);
  const VectorXd w = Weights(pb);
  // Generalized least squares: residuals whitened by the Cholesky factor L of their covariance.
  Eigen::LLT<MatrixXd> llt;
  if (pb.correlated()) {
    llt.compute(pb.residual_cov);
    if (llt.info() != Eigen::Success)
      throw Error(fmt::format("{}: the covariance of the {} residuals is not positive definite (a noise figure of the "
                              "means is zero or the windows overlap)", pb.method, ToString(pb.sensor)));
  }
  LeastSquaresProblem lsq;
  lsq.evaluate = [&](const VectorXd& th, VectorXd* rw, MatrixXd* Jw) {
    VectorXd r;
    MatrixXd J;
    Residuals(pb, th, &r, Jw ? &J : nullptr);
    if (pb.correlated()) {
      *rw = llt.matrixL().solve(r);
      if (Jw) *Jw = llt.matrixL().solve(J);
      return;
    }
    *rw = w.cwiseProduct(r);
    if (Jw) *Jw = w.asDiagonal() * J;
  };
  lsq.accepted = [&](const VectorXd& th0, const VectorXd& th1) {
    const Abs a0 = Absolute(pb, th0), a1 = Absolute(pb, th1);
    VectorXd r1;
    Residuals(pb, th1, &r1, nullptr);
    IterationTrace tr;
    tr.lambda = a0.s.cwiseQuotient(a1.s);  // K_new/K_old
    tr.mu = a1.b - a0.b;
    tr.rms_norm_error = Rms(r1);
    out.trace.push_back(tr);
  };
  const double roundoff = 1e-14 * pb.R;
  lsq.at_roundoff = [&](const VectorXd& th) -> std::string {
    VectorXd r;
    Residuals(pb, th, &r, nullptr);
    if (!(Rms(r) < roundoff)) return "";
    return fmt::format("rms residual {:.2g} {} at round-off", Rms(r), InputUnit(pb.sensor));
  };
  LevenbergMarquardtOptions lo;
  lo.max_iterations = o.max_iterations > 0 ? o.max_iterations : 300;
  lo.step_tolerance = o.tolerance;
  lo.cost_tolerance = o.cost_tolerance;
  lo.step_name = "max relative step";
  const LevenbergMarquardtSummary sum = SolveLevenbergMarquardt(lsq, VectorXd::Zero(pb.n), lo);
  const VectorXd& th = sum.x;
  const MatrixXd& Jw = sum.J;
  const double cost = sum.cost;
  out.status = sum.converged() ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
  if (!sum.converged()) out.message = fmt::format("{}: no convergence: {}", pb.method, sum.text);
  out.iterations = sum.iterations;
  out.termination = sum.text;

  // Covariance.
  const int dof = pb.m() - pb.n;
  bool sing = false;
  const MatrixXd Hinv = SafeInverse(Jw.transpose() * Jw, &sing);
  if (sing) out.warnings.push_back("J^T J is singular: the covariance of the unseen directions is not meaningful");
  double s2 = 1.0;
  if (pb.correlated()) {
    // The noise model is the σ; the scatter inflates it only when chi2 rejects the model.
    if (dof >= 3 && Chi2PValue(cost, dof) < 0.01) s2 = cost / dof;
  } else if (pb.have_noise) {
    // The measured noise is a floor: residual scatter may inflate sigma, not shrink it.
    if (dof >= 3) s2 = std::max(1.0, cost / dof);
  } else if (dof >= 1) {
    s2 = cost / dof;
    if (dof < 3) out.warnings.push_back(fmt::format("covariance from only {} degrees of freedom", dof));
  } else {
    s2 = 0;
    out.warnings.push_back("no standard errors and no redundancy: the covariance is not available (zeros)");
  }
  const Unmodelled consider = ConsiderUnmodelled(pb, th, Jw, Hinv, [&](const VectorXd& r) -> VectorXd {
    if (pb.correlated()) return llt.matrixL().solve(r);
    return w.cwiseProduct(r);
  });
  // The estimate loses the mean error of the unseen terms; residuals stay the fit's.
  Finish(pb, th, s2 * Hinv + consider.cov, &out, th - consider.mean);
  if (pb.correlated()) {
    // GLS reaches the bound of the means' noise model: the bound is the covariance at s² = 1,
    // with the unseen terms as random effects of their spread (docs/theory.md §15.9 (66)).
    TriadCalibration at_bound;
    Finish(pb, th, Hinv + consider.cov, &at_bound, th - consider.mean);
    out.bound_sd = at_bound.covariance.diagonal().cwiseMax(0).cwiseSqrt();
  }
  ChiSquare(cost, dof, pb.have_noise, &out);
  NoiseWarning(pb, o, &out);
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------
// Public API
// ---------------------------------------------------------------------------
DesignAnalysis AnalyzeDesign(Sensor sensor, const std::vector<PositionMean>& positions, double reference,
                             const TriadModel& prior, const NormOptions& options) {
  CheckOptions(options);
  Problem pb = MakeProblem("design", sensor, positions, reference, prior, options.model);
  if (pb.y.empty()) throw Error("design: no positions");
  return Analyze(pb, options);
}

namespace {
Problem MakeTiltProblem(const std::vector<PositionMean>& positions, const TriadCalibration& accel, const Site& site,
                        const TriadModel& gyro_prior, const NormOptions& options) {
  CheckOptions(options);
  const std::string method = "tilt-aided";
  const double R = site.earth_rate_radps;
  Problem pb = MakeProblem(method, Sensor::kGyro, positions, R, gyro_prior, options.model);
  pb.tilt = true;
  const double lat = site.latitude_deg * units::kDeg;
  pb.ref1 = R * std::sin(lat);
  pb.ref2 = R * std::cos(lat);
  if (!(std::abs(pb.ref2) > 1e-3 * R))
    throw Error(fmt::format("{}: latitude {} deg is too close to a pole: the horizontal Earth rate vanishes", method,
                            site.latitude_deg));
  TriadModel am;
  am.scale_factor = accel.scale_factor;
  am.bias = accel.bias;
  if (accel.misalignment) am.misalignment = *accel.misalignment;
  CheckPrior(method + " (accelerometer calibration)", Sensor::kAccel, am);
  CheckMeans(method, Sensor::kAccel, positions);
  for (const PositionMean& pm : positions) pb.v.push_back(am.Input(pm.accel).normalized());
  return pb;
}
}  // namespace

DesignAnalysis AnalyzeTiltAidedDesign(const std::vector<PositionMean>& positions, const TriadCalibration& accel,
                                      const Site& site, const TriadModel& gyro_prior, const NormOptions& options) {
  Problem pb = MakeTiltProblem(positions, accel, site, gyro_prior, options);
  if (pb.y.empty()) throw Error("tilt-aided: no positions");
  return Analyze(pb, options);
}

namespace {
// An error per rest beyond its SEM (rest_error_floor.hpp, docs/theory.md §15.10):
// with independent accelerometer positions, fitted when the SEM weights' chi2
// rejects the model (or given), each rest's variance sigma_p² + f², f iterated
// with the fit until chi2/dof = 1. The result keeps the SEM weights' chi2 (at
// the final estimate) as its model check; its sigma are those with the floor.
TriadCalibration WithErrorFloor(Problem& pb, const NormOptions& o, TriadCalibration out) {
  const ErrorFloorOptions& fo = o.error_floor;
  if (fo.mode == ErrorFloorMode::kOff || pb.tilt || pb.correlated() || !pb.have_noise || pb.sensor != Sensor::kAccel ||
      !out.converged() || out.dof < 3)
    return out;
  const bool given = fo.mode == ErrorFloorMode::kGiven;
  if (!given && !(out.chi2_p_value < fo.reject_p)) return out;
  const int dof = out.dof;
  const VectorXd base = Eigen::Map<const VectorXd>(pb.sigma.data(), static_cast<Eigen::Index>(pb.sigma.size()));
  auto residuals = [](const TriadCalibration& c) {
    VectorXd r(static_cast<Eigen::Index>(c.residuals.size()));
    for (std::size_t k = 0; k < c.residuals.size(); ++k) r(static_cast<Eigen::Index>(k)) = c.residuals[k].norm_after;
    return r;
  };
  ErrorFloor ef;
  ef.chi2_without = out.chi2;
  ef.p_without = out.chi2_p_value;
  ef.dof = dof;
  ef.given = given;
  const TriadCalibration sem_fit = out;
  double f = given ? fo.given : SolveErrorFloor(residuals(out), base, dof);
  for (int it = 0; it < fo.max_iterations; ++it) {
    for (std::size_t k = 0; k < pb.sigma.size(); ++k) pb.sigma[k] = std::hypot(base(static_cast<Eigen::Index>(k)), f);
    out = SolveLM(pb, o);
    ef.iterations = it + 1;
    if (given || !out.converged()) break;
    const double next = SolveErrorFloor(residuals(out), base, dof);
    if (std::abs(next - f) <= 1e-6 * f) break;
    f = next;
  }
  if (!out.converged()) return sem_fit;  // the floor's fit failed: keep the SEM weights' result as it was
  const VectorXd r = residuals(out);
  ef.value = f;
  ef.sd = given ? 0.0 : ErrorFloorSd(r, base, f, dof);
  ef.chi2 = out.chi2;
  // The model check stays that of the SEM weights, at this estimate.
  std::erase_if(out.warnings, [](const std::string& w) { return w.rfind("model ", 0) == 0; });
  ChiSquare(r.cwiseQuotient(base).squaredNorm(), dof, true, &out);
  const double unit = pb.sensor == Sensor::kAccel ? units::kMicroG : 1.0;
  out.warnings.push_back(fmt::format(
      "each rest weighted with an error floor of {:.4g} ± {:.2g} {} ({:.3g} ± {:.2g} ug) added to the standard error "
      "of its mean, {} (docs/theory.md §15.10): the sigma include it",
      f, ef.sd, InputUnit(pb.sensor), f / unit, ef.sd / unit,
      given ? "as given" : fmt::format("since chi2 = {:.4g} for {} dof rejects the standard errors alone (p = {:.2g} < "
                                       "{:.2g}); chi2/dof = 1 with it", ef.chi2_without, dof, ef.p_without, fo.reject_p)));
  out.error_floor = ef;
  return out;
}

// Design check, then LM: the shared body of NormLM and TiltAidedGyro.
TriadCalibration AnalyzeAndSolve(Problem& pb, const NormOptions& options) {
  CheckCount(pb);
  SetSigmas(&pb);
  SetCovariance(&pb, options);
  TriadCalibration pre;
  if (!ApplyDesign(pb, Analyze(pb, options), options, &pre)) return pre;
  TriadCalibration out = SolveLM(pb, options);
  std::string fell_back;
  if (pb.correlated() && out.model_rejected) {
    // Residuals beyond the noise model (unmodelled terms) are not correlated like the noise:
    // solve as independent positions, as before, and say so (docs/theory.md §15.3).
    fell_back = fmt::format("the correlated noise model of the means is rejected (chi2 = {:.4g} with {} "
                            "dof): solved as independent positions instead", out.chi2, out.dof);
    pb.residual_cov.resize(0, 0);
    SetSigmas(&pb);
    out = SolveLM(pb, options);
  }
  if (!pb.correlated()) out = WithErrorFloor(pb, options, std::move(out));
  if (!fell_back.empty()) out.warnings.push_back(fell_back);
  out.dilution = pre.dilution;
  out.condition_number = pre.condition_number;
  out.warnings.insert(out.warnings.begin(), pre.warnings.begin(), pre.warnings.end());
  return out;
}
}  // namespace

TriadCalibration NormLM(Sensor sensor, const std::vector<PositionMean>& positions, double reference,
                        const TriadModel& prior, const NormOptions& options) {
  CheckOptions(options);
  Problem pb = MakeProblem("norm-lm", sensor, positions, reference, prior, options.model);
  TriadCalibration out = AnalyzeAndSolve(pb, options);
  ApplySignCheck(positions, ReferenceEnu(sensor, reference, options.latitude_deg), &out);
  return out;
}

TriadCalibration TiltAidedGyro(const std::vector<PositionMean>& positions, const TriadCalibration& accel,
                               const Site& site, const TriadModel& gyro_prior, const NormOptions& options) {
  Problem pb = MakeTiltProblem(positions, accel, site, gyro_prior, options);
  TriadCalibration out = AnalyzeAndSolve(pb, options);
  // The vertical comes from the accelerometers: their signs are checked too.
  if (out.converged())
    if (std::string m = SignCheck(accel, positions, site.SpecificForceEnu()); !m.empty()) {
      out.status = CalibrationStatus::kFailedCheck;
      out.message = std::move(m);
    }
  ApplySignCheck(positions, site.EarthRateEnu(), &out);
  return out;
}

TriadCalibration NormIterative(Sensor sensor, const std::vector<PositionMean>& positions, double reference,
                               const TriadModel& prior, const NormOptions& options) {
  CheckOptions(options);
  const std::string method = "norm-iterative";
  if (options.model != NormModel::kM6)
    throw UsageError(fmt::format("{}: model {} is not supported; the paper's iteration fits m6 only (use NormLM)",
                                 method, ToString(options.model)));
  Problem pb = MakeProblem(method, sensor, positions, reference, prior, NormModel::kM6);
  CheckCount(pb);
  SetSigmas(&pb);
  SetCovariance(&pb, options);
  TriadCalibration out;
  if (!ApplyDesign(pb, Analyze(pb, options), options, &out)) return out;

  const int P = static_cast<int>(pb.y.size());
  const double R = pb.R;
  const int max_it = options.max_iterations > 0 ? options.max_iterations : 50;
  Vector3d K = pb.K0, B = pb.B0;
  MatrixXd A(P, 6);
  MatrixXd U(P, 3);
  bool converged = false;
  int it = 0;
  double dl = kInf, dm = kInf;
  while (it < max_it) {
    ++it;
    for (int p = 0; p < P; ++p) {
      const Vector3d u = (pb.y[p] - B).cwiseQuotient(K);
      U.row(p) = u.transpose();
      for (int i = 0; i < 3; ++i) {
        A(p, i) = u(i) * u(i) / (R * R);
        A(p, 3 + i) = u(i) / R;
      }
    }
    const VectorXd z = A.colPivHouseholderQr().solve(VectorXd::Ones(P));
    const Vector3d a = z.segment<3>(0);
    const Vector3d b = z.segment<3>(3) * R;
    for (int i = 0; i < 3; ++i)
      if (!(a(i) > 0)) {
        out.status = CalibrationStatus::kFailed;
        out.iterations = it;
        out.message = fmt::format(
            "{}: no real lambda at iteration {}: RES_{} = {:.6g} <= 0; the prior is too far from the truth "
            "or the design cannot separate the {} scale factors (see the dilutions)",
            method, it, kAxis[i], a(i), ToString(sensor));
        return out;
      }
    const Vector3d lambda = a.cwiseSqrt().cwiseInverse();
    const Vector3d mu = -b.cwiseProduct(K).cwiseQuotient(2 * a);
    K = lambda.cwiseProduct(K);
    B += mu;
    IterationTrace tr;
    tr.lambda = lambda;
    tr.mu = mu;
    double ss = 0;
    for (int p = 0; p < P; ++p) {
      const double e = (pb.y[p] - B).cwiseQuotient(K).norm() - R;
      ss += e * e;
    }
    tr.rms_norm_error = std::sqrt(ss / P);
    out.trace.push_back(tr);
    dl = (lambda.array() - 1).abs().maxCoeff();
    dm = mu.cwiseQuotient(K).cwiseAbs().maxCoeff() / R;
    if (!std::isfinite(dl) || !std::isfinite(dm)) break;
    if (dl < options.tolerance && dm < options.tolerance) {
      converged = true;
      break;
    }
  }
  if (converged) {
    out.termination = fmt::format("CONVERGENCE (max|lambda-1| {:.2g} < {:.2g}, max|mu/K|/R {:.2g} < {:.2g})", dl,
                                  options.tolerance, dm, options.tolerance);
  } else {
    out.termination = fmt::format("NO_CONVERGENCE ({} iterations, max|lambda-1| {:.2g}, max|mu/K|/R {:.2g}, tolerance {:.2g})",
                                  it, dl, dm, options.tolerance);
    out.message = fmt::format("{}: no convergence: {}", method, out.termination);
  }
  out.status = converged ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
  out.iterations = it;

  // Algebraic least-squares covariance in (K, B).
  MatrixXd J(P, 6);
  VectorXd rho(P), rad(P);
  for (int p = 0; p < P; ++p) {
    const Vector3d u = (pb.y[p] - B).cwiseQuotient(K);
    U.row(p) = u.transpose();
    rho(p) = u.squaredNorm() - R * R;
    rad(p) = u.norm() - R;
    for (int i = 0; i < 3; ++i) {
      J(p, i) = -2 * u(i) * u(i) / K(i);
      J(p, 3 + i) = -2 * u(i) / K(i);
    }
  }
  double s2 = 0;
  if (P - 6 >= 3) {
    s2 = rho.squaredNorm() / (P - 6);
  } else if (pb.have_noise) {
    double m2 = 0;
    for (double s : pb.sigma) m2 += s * s;
    s2 = 4 * R * R * m2 / P;
  } else {
    out.warnings.push_back("no standard errors and fewer than 3 redundant positions: covariance not available (zeros)");
  }
  bool sing = false;
  const MatrixXd JtJinv = SafeInverse(J.transpose() * J, &sing);
  MatrixXd cov_kb = s2 * JtJinv;
  MatrixXd Srho;  // covariance of rho from that of the means: 4 sum_i u_p,i u_q,i C_i(p, q) / K_i²
  if (pb.correlated()) {
    Srho = MatrixXd::Zero(P, P);
    for (int i = 0; i < 3; ++i) {
      const VectorXd ui = U.col(i) / K(i);
      Srho += 4.0 * ui.asDiagonal() * pb.mean_cov[i] * ui.asDiagonal();
    }
    // The paper's iteration is unweighted least squares in rho: its σ by the sandwich formula.
    cov_kb = JtJinv * J.transpose() * Srho * J * JtJinv;
  }
  // Express through Finish (normalized theta) for residuals; covariance set directly.
  VectorXd th(6);
  th.segment<3>(0) = pb.K0.cwiseQuotient(K) - Vector3d::Ones();  // s = s0 (1 + kappa)
  th.segment<3>(3) = (B - pb.B0).cwiseQuotient(R * pb.K0);
  Finish(pb, th, MatrixXd::Zero(6, 6), &out);
  out.scale_factor = K;
  out.bias = B;
  out.covariance = cov_kb;
  const VectorXd sd = cov_kb.diagonal().cwiseMax(0).cwiseSqrt();
  out.scale_factor_sd = sd.segment<3>(0);
  out.bias_sd = sd.segment<3>(3);
  double chi2 = 0;
  if (pb.correlated()) {
    // The bound: generalized least squares in rho with the same covariance.
    Eigen::LDLT<MatrixXd> ldlt(Srho);
    bool sing_b = false;
    out.bound_sd = SafeInverse(J.transpose() * ldlt.solve(J), &sing_b).diagonal().cwiseMax(0).cwiseSqrt();
    chi2 = rho.dot(ldlt.solve(rho));
    if (P - 6 > 0 && Chi2PValue(chi2, P - 6) < 0.01) {
      // Residuals beyond the noise model: the covariance of before (docs/theory.md §15.3).
      out.covariance = s2 * JtJinv;
      const VectorXd sd0 = out.covariance.diagonal().cwiseMax(0).cwiseSqrt();
      out.scale_factor_sd = sd0.segment<3>(0);
      out.bias_sd = sd0.segment<3>(3);
      out.warnings.push_back(fmt::format("the correlated noise model of the means is rejected (chi2 = {:.4g} with {} "
                                         "dof): the covariance is that of independent positions", chi2, P - 6));
    }
  } else if (pb.have_noise) {
    for (int p = 0; p < P; ++p) chi2 += (rad(p) / pb.sigma[p]) * (rad(p) / pb.sigma[p]);
  }
  ChiSquare(chi2, P - 6, pb.have_noise, &out);
  NoiseWarning(pb, options, &out);
  ApplySignCheck(positions, ReferenceEnu(sensor, reference, options.latitude_deg), &out);
  return out;
}

}  // namespace strapcal
