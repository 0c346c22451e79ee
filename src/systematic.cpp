#include "strapcal/systematic.hpp"

#include <fmt/format.h>

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "strapcal/error.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

constexpr const char* kAxis = "xyz";
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return s;
}

Eigen::Quaterniond RotationVectorQuaternion(const Eigen::Vector3d& r) {
  const double a = r.norm();
  if (a < 1e-9) {
    // exp of a tiny rotation vector, to third order.
    const Eigen::Vector3d h = 0.5 * r * (1.0 - a * a / 24.0);
    return Eigen::Quaterniond(1.0 - a * a / 8.0, h.x(), h.y(), h.z());
  }
  return Eigen::Quaterniond(Eigen::AngleAxisd(a, r / a));
}

// Off-diagonal misalignment entries (row i = sensor i, column j = body axis j).
using Pair = std::array<int, 2>;
const std::vector<Pair>& FullPairs() {
  static const std::vector<Pair> p = {{0, 1}, {0, 2}, {1, 0}, {1, 2}, {2, 0}, {2, 1}};
  return p;
}
const std::vector<Pair>& LowerPairs() {
  static const std::vector<Pair> p = {{1, 0}, {2, 0}, {2, 1}};
  return p;
}

// Where each state lives. Order: φ(3) δv(3) | gyro β κ ε | accel β κ ε [K2] | drift | mean drift over rests (6).
struct Layout {
  int bg = 6, kg = 9, eg = 12;
  int ba = 0, ka = 0, ea = 0, k2 = -1;
  int lv = -1;  // 6 lever-arm states: accelerometer x's place (x, y, z), then y's, relative to z's
  std::vector<Pair> g_pairs, a_pairs;
  int n_cal = 0;  // calibration terms, at states 6 .. 6 + n_cal
  struct Drift {
    int channel = 0;  // 0-2 gyro x-z, 3-5 accel x-z
    double tau = 0;   // s; infinity: random walk
    double sigma = 0; // stationary 1-sigma (GM), or the random-walk density (unit/sqrt(s))
    int index = 0;
  };
  std::vector<Drift> drift;
  int acc = 0;  // 6 states: mean over the rests of each channel's drift
  int n = 0;
  int Beta(int ch) const { return ch < 3 ? bg + ch : ba + ch - 3; }
};

// Noise of one channel in the filter's model (input units).
struct ChannelNoise {
  double white = 0;   // PSD of white noise (unit^2/Hz)
  double lumped = 0;  // PSD of the short Gauss-Markov components, treated as white (unit^2/Hz)
};

// Lever arms of accelerometers x and y relative to z (columns; body frame, m).
using Levers = Eigen::Matrix<double, 3, 2>;

// The current calibration, in the form the sample loop needs.
struct Calib {
  Eigen::Vector3d kg_inv, bg, ka_inv, ba, k2;
  Eigen::Matrix3d lg, la;  // (I + E)^-1
  bool has_k2 = false;
  bool levers_on = false;   // compensate the size effect (and give its Jacobian A)
  Levers lever = Levers::Zero();
  explicit Calib(const ImuModel& m, const Levers* levers = nullptr) {
    if (levers) {
      levers_on = true;
      lever = *levers;
    }
    kg_inv = m.gyro.scale_factor.cwiseInverse();
    ka_inv = m.accel.scale_factor.cwiseInverse();
    bg = m.gyro.bias;
    ba = m.accel.bias;
    k2 = m.accel.second_order;
    has_k2 = k2.cwiseAbs().maxCoeff() > 0;
    lg = (Eigen::Matrix3d::Identity() + m.gyro.misalignment).inverse();
    la = (Eigen::Matrix3d::Identity() + m.accel.misalignment).inverse();
  }
};

// Calibrated increments of sample k over (t_{k-1}, t_k]: normalized counts
// zg = diag(1/K)(y - B)dt, za, the angle (rad) and velocity (m/s) increments.
struct Increment {
  Eigen::Vector3d zg, za, dth, dv;
  double dt = 0;
  // With lever arms: the rate w = dth/dt (rad/s) and the size-effect matrix
  // A = [w x]^2 dt + [dw x] (1/s), so that accelerometer i's velocity increment
  // at its place r_i exceeds the navigation point's by e_i^T A r_i.
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
};

// `w_prev`: the rate of the sample before (rad/s); null: the same as this one's.
void MakeIncrement(const Recording& rec, SampleOutput mode, const Calib& c, std::size_t k, Increment* o,
                   const Eigen::Vector3d* w_prev = nullptr) {
  o->dt = rec.t[k] - rec.t[k - 1];
  if (mode == SampleOutput::kIncrements) {
    o->zg = (rec.gyro[k] - c.bg * o->dt).cwiseProduct(c.kg_inv);
    o->za = (rec.accel[k] - c.ba * o->dt).cwiseProduct(c.ka_inv);
  } else {
    o->zg = (0.5 * (rec.gyro[k - 1] + rec.gyro[k]) - c.bg).cwiseProduct(c.kg_inv) * o->dt;
    o->za = (0.5 * (rec.accel[k - 1] + rec.accel[k]) - c.ba).cwiseProduct(c.ka_inv) * o->dt;
  }
  o->dth = c.lg * o->zg;
  if (c.levers_on) {
    o->w = o->dth / o->dt;
    const Eigen::Matrix3d S = Skew(o->w);
    o->A = S * S * o->dt;
    if (w_prev) o->A += Skew(o->w - *w_prev);
    for (int i = 0; i < 2; ++i) o->za(i) -= o->A.row(i).dot(c.lever.col(i));
  }
  if (c.has_k2)
    o->dv = c.la * (o->za - c.k2.cwiseProduct(o->za.cwiseAbs2()) / o->dt);
  else
    o->dv = c.la * o->za;
}

std::string TermName(bool gyro, const char* what, int i, int j = -1) {
  if (j < 0) return fmt::format("{}_{}_{}", gyro ? "gyro" : "accel", what, kAxis[i]);
  return fmt::format("{}_{}_{}{}", gyro ? "gyro" : "accel", what, kAxis[i], kAxis[j]);
}

// One interval between covariance steps: states (end_prev, end].
struct Interval {
  std::size_t end = 0;
  bool zupt = false;   // zero-velocity update at `end`
  bool accum = false;  // inside a rest: its drift enters the mean over the rests
  int rest = -1;       // index in the used rests
};

// A used rest, with its update window [a, b] (state indices, inclusive).
struct UsedRest {
  std::string label;
  std::size_t i0, i1, a, b;
};

}  // namespace

const char* ToString(SystematicFrame f) { return f == SystematicFrame::kGyros ? "gyros" : "accelerometers"; }

SystematicFrame ParseSystematicFrame(const std::string& w) {
  if (w == "accelerometers" || w == "accel") return SystematicFrame::kAccelerometers;
  if (w == "gyros" || w == "gyro") return SystematicFrame::kGyros;
  throw UsageError(fmt::format("unknown systematic frame \"{}\"; expected accelerometers or gyros", w));
}

ImuModel SystematicFrameEquivalent(const ImuModel& m, SystematicFrame frame) {
  // Row i of M = diag(K)(I + E) is sensor i's axis (scaled) in the body frame.
  // A body frame b' with u_b = R u_b' gives M R; choose R (a rotation) so that
  // the frame triad's M R is lower triangular: M^T = R L^T, the QR of M^T.
  const TriadModel& def = frame == SystematicFrame::kAccelerometers ? m.accel : m.gyro;
  const Eigen::Matrix3d M = def.scale_factor.asDiagonal() * (Eigen::Matrix3d::Identity() + def.misalignment);
  Eigen::HouseholderQR<Eigen::Matrix3d> qr(M.transpose());
  Eigen::Matrix3d R = qr.householderQ();
  Eigen::Matrix3d U = qr.matrixQR().triangularView<Eigen::Upper>();  // = L^T
  // Signs: columns of R and rows of U flipped together so that diag(L) has the signs of K.
  for (int i = 0; i < 3; ++i)
    if (U(i, i) * def.scale_factor(i) < 0) {
      R.col(i) *= -1.0;
      U.row(i) *= -1.0;
    }
  if (R.determinant() < 0) throw Error("SystematicFrameEquivalent: the triad is left-handed");
  ImuModel out = m;
  for (TriadModel* t : {&out.gyro, &out.accel}) {
    const Eigen::Matrix3d Mt = t->scale_factor.asDiagonal() * (Eigen::Matrix3d::Identity() + t->misalignment);
    const Eigen::Matrix3d Mr = Mt * R;
    for (int i = 0; i < 3; ++i) t->scale_factor(i) = Mr(i, i);
    t->misalignment = t->scale_factor.cwiseInverse().asDiagonal() * Mr - Eigen::Matrix3d::Identity();
    for (int i = 0; i < 3; ++i) t->misalignment(i, i) = 0.0;
    t->g_sensitivity = t->g_sensitivity * R;  // G f_b = G R f_b'
  }
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      (frame == SystematicFrame::kAccelerometers ? out.accel : out.gyro).misalignment(i, j) = 0.0;  // exactly
  return out;
}

std::vector<RestWindow> RestsFromSession(const Session& session, const Recording& rec, SampleOutput samples) {
  std::vector<RestWindow> out;
  for (const SessionPosition& p : session.positions) {
    RestWindow w;
    w.label = p.label;
    // Rates: samples with start <= t < end. Increments: whole interval inside: t_{k-1} >= start, t_k <= end.
    std::size_t i0 = rec.LowerIndex(p.start_s);
    if (samples == SampleOutput::kIncrements) {
      while (i0 < rec.size() && (i0 == 0 || rec.t[i0 - 1] < p.start_s - 1e-9)) ++i0;
    }
    std::size_t i1 = rec.LowerIndex(p.end_s);
    if (samples == SampleOutput::kIncrements)
      while (i1 < rec.size() && rec.t[i1] <= p.end_s + 1e-9) ++i1;
    w.i0 = i0;
    w.i1 = std::max(i0, i1);
    out.push_back(w);
  }
  return out;
}

std::vector<RestWindow> RestsFromIntervals(const std::vector<StaticInterval>& intervals) {
  std::vector<RestWindow> out;
  for (const StaticInterval& s : intervals) out.push_back({s.mean.label, s.i0, s.i1});
  return out;
}

Eigen::Matrix3d CoarseAlignment(const Eigen::Vector3d& w, const Eigen::Vector3d& f) {
  if (!(f.norm() > 0) || !f.allFinite() || !w.allFinite())
    throw Error("coarse alignment: the mean specific force is zero or not finite; the IMU was not at rest");
  const Eigen::Vector3d up = f.normalized();
  Eigen::Vector3d h = w - w.dot(up) * up;
  if (!(h.norm() > 0)) {
    // No horizontal Earth rate (pole, or no gyro signal): any horizontal direction.
    h = up.unitOrthogonal();
  }
  const Eigen::Vector3d north = h.normalized();
  const Eigen::Vector3d east = north.cross(up);
  Eigen::Matrix3d c;  // rows: ENU axes in body coordinates
  c.row(0) = east.transpose();
  c.row(1) = north.transpose();
  c.row(2) = up.transpose();
  return c;
}

Strapdown::Strapdown(const Site& site, const Eigen::Matrix3d& c_b_n, const Eigen::Vector3d& v_n)
    : q_(c_b_n), v_(v_n), w_ie_(site.EarthRateEnu()), g_n_(0, 0, -site.gravity_mps2) {
  q_.normalize();
}

void Strapdown::Update(const Eigen::Vector3d& dth, const Eigen::Vector3d& dv, double dt) {
  // Rotation compensation to second order (exact for a constant rate), coning and sculling of the two-sample form.
  const Eigen::Vector3d dth_dv = dth.cross(dv);
  Eigen::Vector3d rot_b = dth, dv_b = dv + 0.5 * dth_dv + dth.cross(dth_dv) / 6.0;
  if (have_prev_) {
    rot_b += prev_dth_.cross(dth) / 12.0;                               // coning
    dv_b += (prev_dth_.cross(dv) + prev_dv_.cross(dth)) / 12.0;         // sculling
  }
  const Eigen::Matrix3d c0 = q_.toRotationMatrix();
  const Eigen::Vector3d zeta = w_ie_ * dt;  // turn of the ENU frame over dt
  dv_n_ = c0 * dv_b - 0.5 * zeta.cross(c0 * dv_b);
  v_ += dv_n_ + (g_n_ - 2.0 * w_ie_.cross(v_)) * dt;
  q_ = RotationVectorQuaternion(-zeta) * q_ * RotationVectorQuaternion(rot_b);
  q_.normalize();
  c_mid_ = c0 * (Eigen::Matrix3d::Identity() + 0.5 * Skew(dth));
  prev_dth_ = dth;
  prev_dv_ = dv;
  have_prev_ = true;
}

void Strapdown::Correct(const Eigen::Vector3d& phi, const Eigen::Vector3d& dv) {
  q_ = RotationVectorQuaternion(phi) * q_;
  q_.normalize();
  v_ -= dv;
}


namespace {

// What one pass leaves.
struct PassOutput {
  Eigen::VectorXd x;  // final state mean
  Eigen::MatrixXd P;  // final covariance
  std::vector<double> trace_t;
  std::vector<Eigen::VectorXd> trace_sd;  // of the reported terms
  std::vector<SystematicRest> rests;
  double chi2 = 0, sum_nu2 = 0;
  int dof = 0;
  Eigen::Matrix3d c0 = Eigen::Matrix3d::Identity();
  bool heading_unseen = false;
};

class Engine {
 public:
  Engine(const Recording& rec, const std::vector<UsedRest>& rests, const Site& site, const ImuModel& prior,
         const SystematicOptions& o)
      : rec_(rec), rests_(rests), site_(site), prior_(prior), o_(o) {
    BuildLayout();
    BuildNoise();
    BuildSchedule();
  }

  const Layout& layout() const { return L_; }
  const std::vector<std::string>& names() const { return names_; }
  const std::vector<std::string>& units() const { return units_; }
  const Eigen::VectorXd& prior_sd() const { return prior_sd_; }
  double rest_time() const { return rest_time_; }
  std::size_t k0() const { return k0_; }
  std::size_t k_end() const { return intervals_.back().end; }

  // Reported terms = calibration states, with the mean drift over the rests added to each bias.
  Eigen::MatrixXd ReportMap() const {
    Eigen::MatrixXd m = Eigen::MatrixXd::Zero(L_.n_cal, L_.n);
    for (int i = 0; i < L_.n_cal; ++i) m(i, 6 + i) = 1.0;
    for (int ch = 0; ch < 6; ++ch) m(L_.Beta(ch) - 6, L_.acc + ch) = 1.0;
    return m;
  }

  // Prior offset of the calibration states: the prior model relative to `cur`.
  Eigen::VectorXd PriorOffset(const ImuModel& cur, const Levers& lever) const {
    Eigen::VectorXd x = Eigen::VectorXd::Zero(L_.n_cal);
    for (int q = 0; L_.lv >= 0 && q < 6; ++q) x(L_.lv - 6 + q) = -lever(q % 3, q / 3);  // the prior is 0
    for (int i = 0; i < 3; ++i) {
      x(L_.bg - 6 + i) = (prior_.gyro.bias(i) - cur.gyro.bias(i)) / cur.gyro.scale_factor(i);
      x(L_.kg - 6 + i) = prior_.gyro.scale_factor(i) / cur.gyro.scale_factor(i) - 1.0;
      x(L_.ba - 6 + i) = (prior_.accel.bias(i) - cur.accel.bias(i)) / cur.accel.scale_factor(i);
      x(L_.ka - 6 + i) = prior_.accel.scale_factor(i) / cur.accel.scale_factor(i) - 1.0;
      if (L_.k2 >= 0) x(L_.k2 - 6 + i) = prior_.accel.second_order(i) - cur.accel.second_order(i);
    }
    for (std::size_t q = 0; q < L_.g_pairs.size(); ++q) {
      const auto [i, j] = L_.g_pairs[q];
      x(L_.eg - 6 + static_cast<int>(q)) = prior_.gyro.misalignment(i, j) - cur.gyro.misalignment(i, j);
    }
    for (std::size_t q = 0; q < L_.a_pairs.size(); ++q) {
      const auto [i, j] = L_.a_pairs[q];
      x(L_.ea - 6 + static_cast<int>(q)) = prior_.accel.misalignment(i, j) - cur.accel.misalignment(i, j);
    }
    return x;
  }

  // The model after a correction dx of the calibration states (bias: + K dx_beta; with `mean` the rest-mean drift too).
  ImuModel Apply(const ImuModel& cur, const Eigen::VectorXd& x, bool with_mean_drift) const {
    ImuModel m = cur;
    for (int i = 0; i < 3; ++i) {
      double bg = x(L_.bg + i), ba = x(L_.ba + i);
      if (with_mean_drift) {
        bg += x(L_.acc + i);
        ba += x(L_.acc + 3 + i);
      }
      m.gyro.bias(i) = cur.gyro.bias(i) + cur.gyro.scale_factor(i) * bg;
      m.gyro.scale_factor(i) = cur.gyro.scale_factor(i) * (1.0 + x(L_.kg + i));
      m.accel.bias(i) = cur.accel.bias(i) + cur.accel.scale_factor(i) * ba;
      m.accel.scale_factor(i) = cur.accel.scale_factor(i) * (1.0 + x(L_.ka + i));
      if (L_.k2 >= 0) m.accel.second_order(i) = cur.accel.second_order(i) + x(L_.k2 + i);
    }
    for (std::size_t q = 0; q < L_.g_pairs.size(); ++q) {
      const auto [i, j] = L_.g_pairs[q];
      m.gyro.misalignment(i, j) += x(L_.eg + static_cast<int>(q));
    }
    for (std::size_t q = 0; q < L_.a_pairs.size(); ++q) {
      const auto [i, j] = L_.a_pairs[q];
      m.accel.misalignment(i, j) += x(L_.ea + static_cast<int>(q));
    }
    return m;
  }

  // The lever arms after a correction x.
  Levers ApplyLevers(const Levers& cur, const Eigen::VectorXd& x) const {
    Levers m = cur;
    for (int q = 0; L_.lv >= 0 && q < 6; ++q) m(q % 3, q / 3) += x(L_.lv + q);
    return m;
  }

  PassOutput Run(const ImuModel& cur, const Levers& lever, int pass) const;

 private:
  void BuildLayout();
  void BuildNoise();
  void BuildSchedule();

  const Recording& rec_;
  const std::vector<UsedRest>& rests_;
  Site site_;
  const ImuModel& prior_;
  const SystematicOptions& o_;
  Layout L_;
  std::vector<std::string> names_, units_;
  Eigen::VectorXd prior_sd_;  // of the calibration terms
  std::array<ChannelNoise, 6> noise_;
  bool iso_g_ = true, iso_a_ = true;
  double zupt_var_ = 0;  // (m/s)^2
  std::size_t k0_ = 0;
  std::vector<Interval> intervals_;
  double rest_time_ = 0;
};

void Engine::BuildLayout() {
  const bool accel_frame = o_.frame == SystematicFrame::kAccelerometers;
  L_.g_pairs = accel_frame ? FullPairs() : LowerPairs();
  L_.a_pairs = accel_frame ? LowerPairs() : FullPairs();
  L_.bg = 6;
  L_.kg = 9;
  L_.eg = 12;
  L_.ba = L_.eg + static_cast<int>(L_.g_pairs.size());
  L_.ka = L_.ba + 3;
  L_.ea = L_.ka + 3;
  int next = L_.ea + static_cast<int>(L_.a_pairs.size());
  if (o_.second_order) {
    L_.k2 = next;
    next += 3;
  }
  if (o_.lever_arms) {
    L_.lv = next;
    next += 6;
  }
  L_.n_cal = next - 6;
  for (int ch = 0; ch < 6; ++ch) {
    const TriadModel& t = ch < 3 ? prior_.gyro : prior_.accel;
    const int i = ch % 3;
    for (const GaussMarkovComponent& c : BiasInstabilityComponents(t.bias_instability(i)))
      if (c.tau_s >= o_.drift_state_min_tau_s) L_.drift.push_back({ch, c.tau_s, c.sigma, next++});
    if (t.random_walk(i) > 0) L_.drift.push_back({ch, INFINITY, t.random_walk(i), next++});
  }
  L_.acc = next;
  L_.n = next + 6;

  // Names, units and prior 1-sigma of the calibration terms.
  const double g0 = units::kStandardGravity;
  prior_sd_.resize(L_.n_cal);
  names_.assign(L_.n_cal, "");
  units_.assign(L_.n_cal, "");
  for (int i = 0; i < 3; ++i) {
    names_[L_.bg - 6 + i] = TermName(true, "bias", i);
    units_[L_.bg - 6 + i] = "rad/s";
    prior_sd_(L_.bg - 6 + i) = o_.gyro_bias_sd_degph * units::kDegPerHour;
    names_[L_.kg - 6 + i] = TermName(true, "scale_factor", i);
    units_[L_.kg - 6 + i] = "1";
    prior_sd_(L_.kg - 6 + i) = o_.gyro_scale_factor_sd_ppm * units::kPpm;
    names_[L_.ba - 6 + i] = TermName(false, "bias", i);
    units_[L_.ba - 6 + i] = "m/s^2";
    prior_sd_(L_.ba - 6 + i) = o_.accel_bias_sd_ug * units::kMicroG;
    names_[L_.ka - 6 + i] = TermName(false, "scale_factor", i);
    units_[L_.ka - 6 + i] = "1";
    prior_sd_(L_.ka - 6 + i) = o_.accel_scale_factor_sd_ppm * units::kPpm;
    if (L_.k2 >= 0) {
      names_[L_.k2 - 6 + i] = TermName(false, "second_order", i);
      units_[L_.k2 - 6 + i] = "1/(m/s^2)";
      prior_sd_(L_.k2 - 6 + i) = o_.accel_second_order_sd_ug_per_g2 * 1e-6 / g0;
    }
  }
  for (int q = 0; L_.lv >= 0 && q < 6; ++q) {
    names_[L_.lv - 6 + q] = fmt::format("accel_lever_arm_{}_{}", kAxis[q / 3], kAxis[q % 3]);
    units_[L_.lv - 6 + q] = "m";
    prior_sd_(L_.lv - 6 + q) = o_.lever_arm_sd_mm * 1e-3;
  }
  for (std::size_t q = 0; q < L_.g_pairs.size(); ++q) {
    const int s = L_.eg - 6 + static_cast<int>(q);
    names_[s] = TermName(true, "misalignment", L_.g_pairs[q][0], L_.g_pairs[q][1]);
    units_[s] = "rad";
    prior_sd_(s) = o_.gyro_misalignment_sd_arcsec * units::kArcsec;
  }
  for (std::size_t q = 0; q < L_.a_pairs.size(); ++q) {
    const int s = L_.ea - 6 + static_cast<int>(q);
    names_[s] = TermName(false, "misalignment", L_.a_pairs[q][0], L_.a_pairs[q][1]);
    units_[s] = "rad";
    prior_sd_(s) = o_.accel_misalignment_sd_arcsec * units::kArcsec;
  }
}

void Engine::BuildNoise() {
  for (int ch = 0; ch < 6; ++ch) {
    const TriadModel& t = ch < 3 ? prior_.gyro : prior_.accel;
    const int i = ch % 3;
    noise_[ch].white = t.white_noise_density(i) * t.white_noise_density(i);
    for (const GaussMarkovComponent& c : BiasInstabilityComponents(t.bias_instability(i)))
      if (c.tau_s < o_.drift_state_min_tau_s) noise_[ch].lumped += 2.0 * c.sigma * c.sigma * c.tau_s;
  }
  auto iso = [&](int c0) {
    const double a = noise_[c0].white + noise_[c0].lumped;
    for (int c = c0 + 1; c < c0 + 3; ++c)
      if (std::abs(noise_[c].white + noise_[c].lumped - a) > 1e-12 * a) return false;
    return true;
  };
  iso_g_ = iso(0);
  iso_a_ = iso(3);
  // Zero-velocity noise: the quantization of the velocity increments, uniform.
  if (o_.zupt_noise_mps > 0) {
    zupt_var_ = o_.zupt_noise_mps * o_.zupt_noise_mps;
  } else {
    double dt = 0;
    if (o_.samples == SampleOutput::kRates && rec_.size() > 1)
      dt = (rec_.t.back() - rec_.t.front()) / static_cast<double>(rec_.size() - 1);
    double v = 0;
    for (int i = 0; i < 3; ++i) {
      const double q = prior_.accel.quantization_counts(i) / std::abs(prior_.accel.scale_factor(i)) *
                       (o_.samples == SampleOutput::kRates ? dt : 1.0);
      v += q * q / 12.0 / 3.0;
    }
    zupt_var_ = std::max(v, 1e-14);  // floor: (1e-7 m/s)^2
  }
}

void Engine::BuildSchedule() {
  // Boundaries (state indices): rest edges, updates every zupt_interval_s
  // inside the update windows, motion split into steps of at most that long.
  k0_ = rests_.front().a;
  const std::size_t k_end = rests_.back().b;
  std::vector<std::size_t> cut;
  for (const UsedRest& r : rests_) {
    for (std::size_t k : {r.i0, r.i1 - 1, r.a, r.b})
      if (k > k0_ && k <= k_end) cut.push_back(k);
    double next_t = rec_.t[r.a] + o_.zupt_interval_s;
    for (std::size_t k = r.a + 1; k <= r.b; ++k)
      if (rec_.t[k] >= next_t - 1e-9) {
        cut.push_back(k);
        next_t = rec_.t[k] + o_.zupt_interval_s;
      }
  }
  cut.push_back(k_end);
  std::sort(cut.begin(), cut.end());
  cut.erase(std::unique(cut.begin(), cut.end()), cut.end());
  std::vector<std::size_t> all;
  std::size_t prev = k0_;
  for (std::size_t c : cut) {
    // Fill long gaps (motion) with steps of at most zupt_interval_s.
    while (rec_.t[c] - rec_.t[prev] > 1.5 * o_.zupt_interval_s) {
      std::size_t k = rec_.LowerIndex(rec_.t[prev] + o_.zupt_interval_s);
      if (k <= prev) k = prev + 1;
      if (k >= c) break;
      all.push_back(k);
      prev = k;
    }
    all.push_back(c);
    prev = c;
  }
  std::size_t r = 0;
  prev = k0_;
  for (std::size_t e : all) {
    Interval iv;
    iv.end = e;
    while (r < rests_.size() && rests_[r].i1 - 1 < e) ++r;
    if (r < rests_.size()) {
      const UsedRest& u = rests_[r];
      iv.zupt = e >= u.a && e <= u.b;
      iv.accum = prev >= u.i0 && e <= u.i1 - 1;
      if (iv.zupt || iv.accum) iv.rest = static_cast<int>(r);
    }
    if (iv.accum) rest_time_ += rec_.t[e] - rec_.t[prev];
    intervals_.push_back(iv);
    prev = e;
  }
}

PassOutput Engine::Run(const ImuModel& cur, const Levers& lever, int pass) const {
  const Layout& L = L_;
  const int n = L.n, nc = L.n_cal;
  const Calib cal(cur, L.lv >= 0 ? &lever : nullptr);
  const SampleOutput mode = o_.samples;
  PassOutput out;

  // Alignment at the first rest, from its update window.
  const UsedRest& r0 = rests_.front();
  Eigen::Vector3d sw = Eigen::Vector3d::Zero(), sf = Eigen::Vector3d::Zero();
  double st = 0;
  Increment inc;
  for (std::size_t k = r0.a + 1; k <= r0.b; ++k) {
    MakeIncrement(rec_, mode, cal, k, &inc);
    sw += inc.dth;
    sf += inc.dv;
    st += inc.dt;
  }
  const Eigen::Vector3d w_mean = sw / st, f_mean = sf / st;
  out.c0 = CoarseAlignment(w_mean, f_mean);
  {
    // Can the gyros see the horizontal Earth rate over the alignment rest?
    const double h = (w_mean - w_mean.dot(f_mean.normalized()) * f_mean.normalized()).norm();
    const double sd = std::sqrt((noise_[0].white + noise_[0].lumped) / st);
    out.heading_unseen = h < 5.0 * sd;
  }
  Strapdown nav(site_, out.c0);

  // The filter works on scaled states x~ = x / sc (prior 1-sigma of order 1):
  // attitude errors of degrees and gyro biases of 1e-9 rad/s in one
  // covariance would lose the small variances to rounding.
  const double tilt = units::DegToRad(o_.initial_tilt_sd_deg), head = units::DegToRad(o_.initial_heading_sd_deg);
  Eigen::VectorXd sc(n);
  sc << tilt, tilt, head, 1e-3, 1e-3, 1e-3, prior_sd_, Eigen::VectorXd::Ones(n - 6 - nc);
  std::array<double, 6> drift_scale{};
  for (const auto& d : L.drift) {
    const double v = std::isinf(d.tau) ? d.sigma * std::sqrt(std::max(rec_.t.back() - rec_.t.front(), 1.0)) : d.sigma;
    sc(d.index) = v;
    drift_scale[d.channel] = std::max(drift_scale[d.channel], v);
  }
  for (int ch = 0; ch < 6; ++ch) sc(L.acc + ch) = drift_scale[ch] > 0 ? drift_scale[ch] : prior_sd_(L.Beta(ch) - 6);

  Eigen::VectorXd x = Eigen::VectorXd::Zero(n);
  x.segment(6, nc) = PriorOffset(cur, lever).cwiseQuotient(prior_sd_);
  Eigen::MatrixXd P = Eigen::MatrixXd::Zero(n, n);
  P(0, 0) = P(1, 1) = P(2, 2) = 1.0;
  for (int i = 3; i < 6; ++i) P(i, i) = 1e-8;  // (1e-7 m/s)^2: the start is at rest
  for (int i = 0; i < nc; ++i) P(6 + i, 6 + i) = 1.0;
  for (const auto& d : L.drift) P(d.index, d.index) = std::isinf(d.tau) ? 0.0 : 1.0;

  const Eigen::Vector3d w_ie = site_.EarthRateEnu();
  const Eigen::Vector3d f_n = site_.SpecificForceEnu();
  const Eigen::Matrix3d A_c = Skew(f_n);
  const int n_g = 6 + static_cast<int>(L.g_pairs.size());  // gyro calibration columns (after the 6 nav columns)
  const int cg0 = 6;                                        // first gyro column in T

  // Transition of one interval, physical units: T = [T_nn | T_np] (6 x (6 + nc)) for the nav rows.
  Eigen::MatrixXd T(6, 6 + nc);
  Eigen::MatrixXd N(6, n);
  Eigen::Vector3d dv_int;
  Eigen::Matrix3d Dphi_sum, Dv_sum;
  Eigen::MatrixXd tmp_nav(6, n), tmp_acc(6, n), Pt(n, n), Q = Eigen::MatrixXd::Zero(12, 12);
  std::vector<SystematicRest> rest_out(rests_.size());
  std::vector<double> rest_nu2(rests_.size(), 0.0), rest_S(rests_.size(), 0.0);
  for (std::size_t r = 0; r < rests_.size(); ++r) rest_out[r].label = rests_[r].label;

  const double dg = noise_[0].white + noise_[0].lumped, da = noise_[3].white + noise_[3].lumped;
  const Eigen::Vector3d Dg(noise_[0].white + noise_[0].lumped, noise_[1].white + noise_[1].lumped,
                           noise_[2].white + noise_[2].lumped);
  const Eigen::Vector3d Da(noise_[3].white + noise_[3].lumped, noise_[4].white + noise_[4].lumped,
                           noise_[5].white + noise_[5].lumped);
  const Eigen::Vector3d lump_g(noise_[0].lumped, noise_[1].lumped, noise_[2].lumped);
  const Eigen::Vector3d lump_a(noise_[3].lumped, noise_[4].lumped, noise_[5].lumped);
  // Indices of the 12 states that take white noise: phi, v, mean drift of the gyros, of the accelerometers.
  std::array<int, 12> qi;
  for (int i = 0; i < 6; ++i) qi[i] = i;
  for (int i = 0; i < 6; ++i) qi[6 + i] = L.acc + i;

  // M <- Phi~ M (scaled), with N~ the nav rows.
  auto row_op = [&](Eigen::MatrixXd& M, double h, double w_acc) {
    tmp_nav.resize(6, M.cols());
    tmp_nav.noalias() = N * M;
    if (w_acc > 0) {
      tmp_acc.setZero(6, M.cols());
      for (const auto& d : L.drift) {
        const double f = std::isinf(d.tau) ? 1.0 : d.tau / h * (1.0 - std::exp(-h / d.tau));
        tmp_acc.row(d.channel) += (w_acc * f * sc(d.index) / sc(L.acc + d.channel)) * M.row(d.index);
      }
    }
    for (const auto& d : L.drift)
      if (!std::isinf(d.tau)) M.row(d.index) *= std::exp(-h / d.tau);
    M.topRows(6) = tmp_nav;
    if (w_acc > 0) M.middleRows(L.acc, 6) += tmp_acc;
  };

  std::size_t prev = k0_;
  Eigen::Vector3d w_prev = Eigen::Vector3d::Zero();  // rate of the sample before (lever arms)
  if (L.lv >= 0 && k0_ >= 1) {
    MakeIncrement(rec_, mode, cal, k0_, &inc);
    w_prev = inc.w;
  }
  const std::size_t total = intervals_.back().end - k0_;
  std::size_t next_progress = 0;
  for (const Interval& iv : intervals_) {
    T.setZero();
    T.leftCols(6).setIdentity();
    dv_int.setZero();
    Dphi_sum.setZero();
    Dv_sum.setZero();
    const double h = rec_.t[iv.end] - rec_.t[prev];
    for (std::size_t k = prev + 1; k <= iv.end; ++k) {
      MakeIncrement(rec_, mode, cal, k, &inc, &w_prev);
      w_prev = inc.w;
      nav.Update(inc.dth, inc.dv, inc.dt);
      const Eigen::Matrix3d& cm = nav.last_c_mid();
      const Eigen::Vector3d& dvn = nav.last_dv_n();
      dv_int += dvn;
      // Gyro columns: v picks up the attitude error they caused so far, then the attitude error grows.
      for (int c = cg0; c < cg0 + n_g; ++c) {
        const Eigen::Vector3d tp = T.block<3, 1>(0, c);
        T.block<3, 1>(3, c) += dvn.cross(tp);
      }
      const Eigen::Matrix3d Mg = cm * cal.lg, Ma = cm * cal.la;
      for (int i = 0; i < 3; ++i) {
        T.block<3, 1>(0, L.bg + i) -= Mg.col(i) * inc.dt;
        T.block<3, 1>(0, L.kg + i) -= Mg.col(i) * inc.zg(i);
        T.block<3, 1>(3, L.ba + i) += Ma.col(i) * inc.dt;
        T.block<3, 1>(3, L.ka + i) += Ma.col(i) * inc.za(i);
        if (L.k2 >= 0) T.block<3, 1>(3, L.k2 + i) += Ma.col(i) * (inc.dv(i) * inc.dv(i) / inc.dt);
      }
      for (std::size_t q = 0; q < L.g_pairs.size(); ++q)
        T.block<3, 1>(0, L.eg + static_cast<int>(q)) -= Mg.col(L.g_pairs[q][0]) * inc.dth(L.g_pairs[q][1]);
      if (L.lv >= 0)
        for (int a = 0; a < 2; ++a) T.block<3, 3>(3, L.lv + 3 * a) += Ma.col(a) * inc.A.row(a);
      for (std::size_t q = 0; q < L.a_pairs.size(); ++q)
        T.block<3, 1>(3, L.ea + static_cast<int>(q)) += Ma.col(L.a_pairs[q][0]) * inc.dv(L.a_pairs[q][1]);
      if (!iso_g_) Dphi_sum += cm * Dg.asDiagonal() * cm.transpose() * inc.dt;
      if (!iso_a_) Dv_sum += cm * Da.asDiagonal() * cm.transpose() * inc.dt;
    }
    // Nav block of the interval: Earth rate turns the attitude error; v picks up f x phi; Coriolis.
    T.block<3, 3>(0, 0) = Eigen::Matrix3d::Identity() - Skew(w_ie * h);
    T.block<3, 3>(3, 0) = Skew(dv_int);
    T.block<3, 3>(3, 3) = Eigen::Matrix3d::Identity() - 2.0 * Skew(w_ie) * h;
    N.setZero();
    N.leftCols(6 + nc) = T;
    for (const auto& d : L.drift) {
      const double f = std::isinf(d.tau) ? 1.0 : d.tau / h * (1.0 - std::exp(-h / d.tau));
      N.col(d.index) = T.col(L.Beta(d.channel)) * f;
    }
    for (int i = 0; i < 6; ++i) N.row(i) /= sc(i);
    for (int j = 0; j < n; ++j) N.col(j) *= sc(j);
    const double w_acc = iv.accum && rest_time_ > 0 ? h / rest_time_ : 0.0;  // weight of this interval's mean

    // Mean and covariance: x <- Phi x, P <- Phi P Phi^T + Q.
    {
      Eigen::MatrixXd xm = x;
      row_op(xm, h, w_acc);
      x = xm.col(0);
      row_op(P, h, w_acc);
      Pt = P.transpose();
      row_op(Pt, h, w_acc);
      P = Pt.transpose();
    }
    // Process noise: white (and short Gauss-Markov) noise of both triads over h (physical units, then scaled).
    const Eigen::Matrix3d C = nav.c_b_n();
    const Eigen::Matrix3d Dphi = iso_g_ ? Eigen::Matrix3d(dg * Eigen::Matrix3d::Identity()) : Eigen::Matrix3d(Dphi_sum / h);
    const Eigen::Matrix3d Dv = iso_a_ ? Eigen::Matrix3d(da * Eigen::Matrix3d::Identity()) : Eigen::Matrix3d(Dv_sum / h);
    Q.setZero();
    Q.block<3, 3>(0, 0) = Dphi * h;
    Q.block<3, 3>(3, 0) = A_c * Dphi * (h * h / 2);
    Q.block<3, 3>(0, 3) = Q.block<3, 3>(3, 0).transpose();
    Q.block<3, 3>(3, 3) = Dv * h + A_c * Dphi * A_c.transpose() * (h * h * h / 3);
    if (w_acc > 0) {
      // The short components also move the mean over the rests, with the same noise.
      const double w = 1.0 / rest_time_;
      Q.block<3, 3>(6, 6) = lump_g.asDiagonal() * (h * w * w);
      Q.block<3, 3>(6, 0) = -w * lump_g.asDiagonal() * C.transpose() * h;
      Q.block<3, 3>(6, 3) = -w * lump_g.asDiagonal() * C.transpose() * A_c.transpose() * (h * h / 2);
      Q.block<3, 3>(9, 9) = lump_a.asDiagonal() * (h * w * w);
      Q.block<3, 3>(9, 3) = w * lump_a.asDiagonal() * C.transpose() * h;
      Q.block<3, 3>(0, 6) = Q.block<3, 3>(6, 0).transpose();
      Q.block<3, 3>(3, 6) = Q.block<3, 3>(6, 3).transpose();
      Q.block<3, 3>(3, 9) = Q.block<3, 3>(9, 3).transpose();
    }
    for (int a = 0; a < 12; ++a)
      for (int b = 0; b < 12; ++b)
        if (Q(a, b) != 0.0) P(qi[a], qi[b]) += Q(a, b) / (sc(qi[a]) * sc(qi[b]));
    // Drift noise over h, exact for a Gauss-Markov (or random-walk) component:
    // its end value d(h) and its integral I over the interval, which moves the
    // attitude (gyros) or velocity (accelerometers) and the mean over the rests.
    for (const auto& d : L.drift) {
      double vI, vE, cIE;
      const double s2 = d.sigma * d.sigma;
      if (std::isinf(d.tau)) {
        vE = s2 * h;
        vI = s2 * h * h * h / 3.0;
        cIE = s2 * h * h / 2.0;
      } else {
        const double a = std::exp(-h / d.tau), t = d.tau;
        vE = s2 * (1.0 - a * a);
        vI = s2 * t * t * (2.0 * h / t - 3.0 + 4.0 * a - a * a);
        cIE = s2 * t * (1.0 - a) * (1.0 - a);
      }
      std::array<std::pair<int, double>, 7> g;
      int m = 0;
      const Eigen::Vector3d col = C.col(d.channel % 3);
      if (d.channel < 3) {
        const Eigen::Vector3d av = A_c * (-col) * (h / 2.0);
        for (int r = 0; r < 3; ++r) g[m++] = {r, -col(r)};
        for (int r = 0; r < 3; ++r) g[m++] = {3 + r, av(r)};
      } else {
        for (int r = 0; r < 3; ++r) g[m++] = {3 + r, col(r)};
      }
      if (w_acc > 0) g[m++] = {L.acc + d.channel, 1.0 / rest_time_};
      const int j = d.index;
      for (int u = 0; u < m; ++u) {
        const auto [pu, gu] = g[u];
        for (int v = 0; v < m; ++v) {
          const auto [pv, gv] = g[v];
          P(pu, pv) += vI * gu * gv / (sc(pu) * sc(pv));
        }
        const double c = cIE * gu / (sc(pu) * sc(j));
        P(pu, j) += c;
        P(j, pu) += c;
      }
      P(j, j) += vE / (sc(j) * sc(j));
    }

    // Zero velocity: z = v_nav = dv + noise; three scalar updates.
    if (iv.zupt) {
      const Eigen::Vector3d z = nav.velocity();
      for (int i = 0; i < 3; ++i) {
        const int s = 3 + i;
        const Eigen::VectorXd p = P.col(s) * sc(s);  // P~ H~^T
        const double S = sc(s) * p(s) + zupt_var_;
        const double nu = z(i) - sc(s) * x(s);
        const Eigen::VectorXd K = p / S;
        x += K * nu;
        // Joseph form, written for a scalar update (symmetric by construction).
        P.noalias() -= K * p.transpose();
        P.noalias() -= p * K.transpose();
        P.noalias() += (S * K) * K.transpose();
        out.chi2 += nu * nu / S;
        out.sum_nu2 += nu * nu;
        ++out.dof;
        if (iv.rest >= 0) {
          rest_out[iv.rest].chi2 += nu * nu / S;
          rest_nu2[iv.rest] += nu * nu;
          rest_S[iv.rest] += S;
        }
      }
      if (iv.rest >= 0) {
        ++rest_out[iv.rest].updates;
        if (rest_out[iv.rest].updates == 1) rest_out[iv.rest].start_s = rec_.t[iv.end];
        rest_out[iv.rest].end_s = rec_.t[iv.end];
      }
      // No feedback within a pass: estimates along directions the data have not yet
      // separated (heading and the East gyro bias, tilt and the horizontal accel biases)
      // would move the nav off the truth and spoil the linearization; the nav stays
      // on the pass's calibration and the states carry its whole error.
      if (iv.rest >= 0) rest_out[iv.rest].c_b_n = RotationVectorQuaternion(x.segment<3>(0).cwiseProduct(sc.segment<3>(0))).toRotationMatrix() * nav.c_b_n();
    }
    // Trace: 1-sigma of the reported terms (physical units).
    {
      Eigen::VectorXd sd(nc);
      for (int i = 0; i < nc; ++i) sd(i) = P(6 + i, 6 + i) * sc(6 + i) * sc(6 + i);
      for (int ch = 0; ch < 6; ++ch) {
        const int b = L.Beta(ch), a = L.acc + ch;
        sd(b - 6) += P(a, a) * sc(a) * sc(a) + 2.0 * P(b, a) * sc(b) * sc(a);
      }
      out.trace_t.push_back(rec_.t[iv.end]);
      out.trace_sd.push_back(sd.cwiseMax(0.0).cwiseSqrt());
    }
    prev = iv.end;
    if (o_.progress && iv.end - k0_ >= next_progress) {
      o_.progress(pass, static_cast<double>(iv.end - k0_) / static_cast<double>(total));
      next_progress = iv.end - k0_ + total / 100 + 1;
    }
  }
  for (std::size_t r = 0; r < rests_.size(); ++r) {
    const int m = 3 * rest_out[r].updates;
    if (m > 0) {
      rest_out[r].rms_innovation_mps = std::sqrt(rest_nu2[r] / m);
      rest_out[r].rms_predicted_mps = std::sqrt(rest_S[r] / m);
    }
  }
  out.rests = rest_out;
  out.x = x.cwiseProduct(sc);
  out.P = sc.asDiagonal() * P * sc.asDiagonal();
  return out;
}

}  // namespace

std::string SystematicOptions::Validate() const {
  auto positive = [](double v) { return std::isfinite(v) && v > 0; };
  const std::pair<const char*, double> sds[] = {
      {"gyro_bias_sd_degph (deg/h)", gyro_bias_sd_degph},
      {"gyro_scale_factor_sd_ppm (ppm)", gyro_scale_factor_sd_ppm},
      {"gyro_misalignment_sd_arcsec (arcsec)", gyro_misalignment_sd_arcsec},
      {"accel_bias_sd_ug (ug)", accel_bias_sd_ug},
      {"accel_scale_factor_sd_ppm (ppm)", accel_scale_factor_sd_ppm},
      {"accel_misalignment_sd_arcsec (arcsec)", accel_misalignment_sd_arcsec},
      {"accel_second_order_sd_ug_per_g2 (ug/g^2)", accel_second_order_sd_ug_per_g2},
      {"lever_arm_sd_mm (mm)", lever_arm_sd_mm},
      {"initial_tilt_sd_deg (deg)", initial_tilt_sd_deg},
      {"initial_heading_sd_deg (deg)", initial_heading_sd_deg},
      {"zupt_interval_s (s)", zupt_interval_s},
      {"min_align_s (s)", min_align_s},
      {"drift_state_min_tau_s (s)", drift_state_min_tau_s},
      {"step_tolerance (1)", step_tolerance},
      {"rest_rate_tolerance_deg_s (deg/s)", rest_rate_tolerance_deg_s},
      {"rest_force_tolerance_mg (mg)", rest_force_tolerance_mg},
      {"latitude_check_sigma (1)", latitude_check_sigma}};
  for (const auto& [name, v] : sds) {
    if (!positive(v)) {
      const std::string n = name;
      const auto sp = n.find(' ');
      return fmt::format("invalid option: {} = {} {}; expected > 0", n.substr(0, sp), v, n.substr(sp + 1));
    }
  }
  if (initial_heading_sd_deg > 90) return fmt::format("invalid option: initial_heading_sd_deg = {} (deg); expected <= 90", initial_heading_sd_deg);
  if (!(trim_s >= 0) || !std::isfinite(trim_s)) return fmt::format("invalid option: trim_s = {} (s); expected >= 0", trim_s);
  if (!(min_rest_s >= 0) || !std::isfinite(min_rest_s))
    return fmt::format("invalid option: min_rest_s = {} (s); expected >= 0", min_rest_s);
  if (!(zupt_noise_mps >= 0) || !std::isfinite(zupt_noise_mps))
    return fmt::format("invalid option: zupt_noise_mps = {} (m/s); expected >= 0", zupt_noise_mps);
  if (max_passes < 1) return fmt::format("invalid option: max_passes = {} (1); expected >= 1", max_passes);
  if (!(max_sigma_ratio > 0 && max_sigma_ratio <= 1))
    return fmt::format("invalid option: max_sigma_ratio = {} (1); expected in (0, 1]", max_sigma_ratio);
  return "";
}

int SystematicResult::TermIndex(const std::string& name) const {
  for (std::size_t i = 0; i < terms.size(); ++i)
    if (terms[i].name == name) return static_cast<int>(i);
  return -1;
}

}  // namespace strapcal

namespace strapcal {
namespace {

// Engineering unit of a term: value scale and name.
struct Eng {
  double scale;
  const char* unit;
};
Eng EngOf(const std::string& name) {
  if (name.find("gyro_bias") == 0) return {1.0 / units::kDegPerHour, "deg/h"};
  if (name.find("accel_bias") == 0) return {1.0 / units::kMicroG, "ug"};
  if (name.find("scale_factor") != std::string::npos) return {1e6, "ppm"};
  if (name.find("misalignment") != std::string::npos) return {1.0 / units::kArcsec, "arcsec"};
  if (name.find("second_order") != std::string::npos) return {units::kStandardGravity / 1e-6, "ug/g^2"};
  if (name.find("lever_arm") != std::string::npos) return {1e3, "mm"};
  return {1.0, "?"};
}

// What the sequence did: turn angle about each body axis (rad) and the
// gravity directions of the rests (body frame), for the observability message.
struct MotionSummary {
  Eigen::Vector3d turned = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> up;  // unit specific force at each rest
  bool Turned(int j) const { return turned(j) > units::DegToRad(45); }
  bool UpAndDown(int j) const {
    bool u = false, d = false;
    for (const auto& v : up) {
      u = u || v(j) > 0.7;
      d = d || v(j) < -0.7;
    }
    return u && d;
  }
  bool VerticalAndLevel(int j) const {
    bool v = false, l = false;
    for (const auto& x : up) {
      v = v || std::abs(x(j)) > 0.7;
      l = l || std::abs(x(j)) < 0.3;
    }
    return v && l;
  }
};

// The motion a term needs, and whether the sequence has it.
std::string MotionFor(const std::string& name, const MotionSummary& m) {
  const int j = static_cast<int>(std::string("xyz").find(name.back()));  // the input axis the term acts on
  std::string need;
  bool have = true;
  if (name.find("accel_lever_arm") == 0) {
    need = "turns about two body axes or more (the size effect is seen through the rotation)";
    have = (m.Turned(0) ? 1 : 0) + (m.Turned(1) ? 1 : 0) + (m.Turned(2) ? 1 : 0) >= 2;
  } else if (name.find("gyro_scale_factor") == 0 || name.find("gyro_misalignment") == 0) {
    need = fmt::format("a rotation about body {}", name.back());
    have = m.Turned(j);
  } else if (name.find("gyro_bias") == 0) {
    need = fmt::format("rests with body {} vertical and level", name.back());
    have = m.VerticalAndLevel(j);
  } else if (name.find("accel_second_order") == 0) {
    need = fmt::format("rests with body {} vertical and level", name.back());
    have = m.VerticalAndLevel(j);
  } else {
    need = fmt::format("rests with body {} up and with body {} down", name.back(), name.back());
    have = m.UpAndDown(j);
  }
  if (have) return "the sequence has " + need + ", but the term is not separated from the others listed";
  return "it needs " + need;
}

// Means over a rest's update window with a calibration: rate (rad/s), force (m/s^2), duration (s).
void RestMeans(const Recording& rec, SampleOutput mode, const Calib& c, const UsedRest& r, Eigen::Vector3d* w,
               Eigen::Vector3d* f, double* T) {
  Eigen::Vector3d sw = Eigen::Vector3d::Zero(), sf = Eigen::Vector3d::Zero();
  double st = 0;
  Increment inc;
  for (std::size_t k = r.a + 1; k <= r.b; ++k) {
    MakeIncrement(rec, mode, c, k, &inc);
    sw += inc.dth;
    sf += inc.dv;
    st += inc.dt;
  }
  *w = sw / st;
  *f = sf / st;
  *T = st;
}

// Earth rate along the vertical from the rests' means: y_p = w_p . u_p = s + u_p^T b
// (s = Omega sin(lat), b a residual gyro bias), weighted least squares.
struct LatitudeFit {
  bool ok = false;
  double s = 0, s_sd = 0;
  int rests = 0;
  std::string why;  // when not ok
};

LatitudeFit FitLatitude(const Recording& rec, SampleOutput mode, const ImuModel& m, const std::vector<UsedRest>& rests,
                        double white_psd, double flicker_sd) {
  LatitudeFit fit;
  const Calib c(m);
  const int P = static_cast<int>(rests.size());
  fit.rests = P;
  if (P < 5) {
    fit.why = fmt::format("{} rests; the check needs at least 5 in different attitudes", P);
    return fit;
  }
  Eigen::MatrixXd A(P, 4);
  Eigen::VectorXd y(P), w(P);
  for (int p = 0; p < P; ++p) {
    Eigen::Vector3d wm, fm;
    double T;
    RestMeans(rec, mode, c, rests[p], &wm, &fm, &T);
    const Eigen::Vector3d u = fm.normalized();
    A(p, 0) = 1.0;
    A.block<1, 3>(p, 1) = u.transpose();
    y(p) = wm.dot(u);
    w(p) = 1.0 / std::sqrt(white_psd / T + flicker_sd * flicker_sd);
  }
  const Eigen::MatrixXd Aw = w.asDiagonal() * A;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(Aw, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd sv = svd.singularValues();
  if (sv(3) < 1e-6 * sv(0)) {
    fit.why = "the rests' attitudes do not separate the vertical Earth rate from the gyro bias";
    return fit;
  }
  const Eigen::VectorXd th = svd.solve(w.asDiagonal() * y);
  const Eigen::MatrixXd cov = (Aw.transpose() * Aw).inverse();
  const double chi2 = (Aw * th - w.asDiagonal() * y).squaredNorm();
  const int dof = P - 4;
  const double inflate = dof > 0 ? std::max(1.0, chi2 / dof) : 1.0;
  fit.ok = true;
  fit.s = th(0);
  fit.s_sd = std::sqrt(cov(0, 0) * inflate);
  return fit;
}

void CheckLatitude(const LatitudeFit& fit, const Site& site, double model_sd, double nsigma, const char* when) {
  if (!fit.ok) return;
  const double Om = site.earth_rate_radps;
  const double expect = Om * std::sin(units::DegToRad(site.latitude_deg));
  const double sd = std::sqrt(fit.s_sd * fit.s_sd + model_sd * model_sd);
  if (std::abs(fit.s - expect) <= nsigma * sd) return;
  const double lat = units::RadToDeg(std::asin(std::clamp(fit.s / Om, -1.0, 1.0)));
  const double c = std::max(std::cos(units::DegToRad(lat)), 1e-3);
  throw Error(fmt::format(
      "systematic: the site latitude {:.4f} deg disagrees with the recording: the {} gyro and accelerometer means "
      "at the {} rests give {:.3f} +- {:.3f} deg (Earth rate along the vertical {:.4f} +- {:.4f} deg/h; {:.4f} deg/h "
      "at the site's latitude); check the latitude (south is negative)",
      site.latitude_deg, when, fit.rests, lat, units::RadToDeg(sd / (Om * c)), units::RadpsToDegph(fit.s),
      units::RadpsToDegph(sd), units::RadpsToDegph(expect)));
}

}  // namespace

SystematicResult SystematicCalibrate(const Recording& rec, const std::vector<RestWindow>& rests_in, const Site& site,
                                     const ImuModel& prior, const SystematicOptions& o) {
  const auto wall0 = std::chrono::steady_clock::now();
  if (const std::string bad = o.Validate(); !bad.empty()) throw UsageError(bad);
  SystematicResult res;
  res.prior = prior;
  res.frame = o.frame;

  // The recording.
  const std::size_t n = rec.size();
  if (rec.gyro.size() != n || rec.accel.size() != n)
    throw Error(fmt::format("systematic: the recording has {} times, {} gyro and {} accelerometer samples; expected "
                            "the same number",
                            n, rec.gyro.size(), rec.accel.size()));
  if (n < 3) throw Error(fmt::format("systematic: the recording has {} samples; expected many more", n));
  for (std::size_t k = 0; k < n; ++k) {
    if (!std::isfinite(rec.t[k]) || (k > 0 && !(rec.t[k] > rec.t[k - 1])))
      throw Error(fmt::format("systematic: sample {}: time {} s is not finite or not after the previous one ({} s)", k,
                              rec.t[k], k > 0 ? rec.t[k - 1] : kNaN));
    if (!rec.gyro[k].allFinite() || !rec.accel[k].allFinite())
      throw Error(fmt::format("systematic: sample {} (t = {} s) holds a value that is not finite", k, rec.t[k]));
  }
  // The prior and its noise specification.
  for (Sensor s : {Sensor::kGyro, Sensor::kAccel}) {
    const TriadModel& t = prior.triad(s);
    for (int i = 0; i < 3; ++i) {
      if (!std::isfinite(t.scale_factor(i)) || t.scale_factor(i) == 0.0)
        throw Error(fmt::format("systematic: the prior {} {} scale factor is {} (counts per {}); expected a finite "
                                "non-zero value",
                                ToString(s), kAxis[i], t.scale_factor(i), InputUnit(s)));
      if (!(t.white_noise_density(i) > 0) || !std::isfinite(t.white_noise_density(i)))
        throw Error(fmt::format(
            "systematic: the prior gives no white noise for {} {} (white_noise_density = {} {}/sqrt(Hz)); the filter "
            "needs the noise specification of both triads (angle and velocity random walk, bias instability)",
            ToString(s), kAxis[i], t.white_noise_density(i), InputUnit(s)));
    }
  }

  // The rests: in the recording, in order, long enough; the first long one aligns.
  if (rests_in.empty())
    throw Error("systematic: the recording has no rest; the filter needs zero-velocity rests (a first rest of at "
                "least " + fmt::format("{:g}", o.min_align_s) +
                " s to align, then rests between the rotations): give the session's static positions or detected "
                "static intervals");
  std::vector<UsedRest> used;
  std::size_t prev_end = 0;
  for (std::size_t r = 0; r < rests_in.size(); ++r) {
    const RestWindow& w = rests_in[r];
    const std::string label = w.label.empty() ? fmt::format("#{}", r + 1) : w.label;
    if (w.i1 > n || w.i0 + 2 > w.i1)
      throw Error(fmt::format("systematic: rest \"{}\" spans samples {} to {}, outside the recording's {} samples or "
                              "shorter than 2 samples",
                              label, w.i0, w.i1, n));
    if (w.i0 < prev_end)
      throw Error(fmt::format("systematic: rest \"{}\" (samples {} to {}) starts before the rest before it ends ({}); "
                              "give the rests in time order, not overlapping",
                              label, w.i0, w.i1, prev_end));
    prev_end = w.i1;
    UsedRest u{label, w.i0, w.i1, 0, 0};
    u.a = std::max<std::size_t>(rec.LowerIndex(rec.t[w.i0] + o.trim_s), std::max<std::size_t>(w.i0, 1));
    const double t_b = rec.t[w.i1 - 1] - o.trim_s;
    std::size_t b = w.i1 - 1;
    while (b > u.a && rec.t[b] > t_b + 1e-12) --b;
    u.b = b;
    const double dur = u.b > u.a ? rec.t[u.b] - rec.t[u.a] : 0.0;
    const bool align = used.empty();
    if (dur < (align ? o.min_align_s : o.min_rest_s) || u.b <= u.a) {
      res.warnings.push_back(fmt::format("rest \"{}\" ({:.2f} s to {:.2f} s) lasts {:.2f} s after trimming {:g} s at "
                                         "each end; {} {:g} s: not used",
                                         label, rec.t[w.i0], rec.t[w.i1 - 1], dur, o.trim_s,
                                         align ? "the alignment rest needs" : "a rest needs", align ? o.min_align_s : o.min_rest_s));
      continue;
    }
    used.push_back(u);
  }
  if (used.empty())
    throw Error(fmt::format("systematic: none of the {} rests is long enough: the first needs {:g} s to align and the "
                            "others {:g} s after trimming {:g} s at each end; the recording was never at rest long "
                            "enough",
                            rests_in.size(), o.min_align_s, o.min_rest_s, o.trim_s));
  if (used.size() < 2)
    throw Error(fmt::format("systematic: only rest \"{}\" is usable; the filter needs rests before and after the "
                            "rotations (at least 2, many more for every term)",
                            used.front().label));

  // Every rest must be at rest (prior calibration, 1-s means).
  MotionSummary motion;
  {
    const Calib c(prior);
    const double Om = site.earth_rate_radps, g = site.gravity_mps2;
    const double sig_w = std::sqrt(prior.gyro.white_noise_density.squaredNorm() / 3.0);
    const double sig_f = std::sqrt(prior.accel.white_noise_density.squaredNorm() / 3.0);
    const double w_tol = std::max(units::DegToRad(o.rest_rate_tolerance_deg_s), 10.0 * sig_w);
    const double f_tol = std::max(o.rest_force_tolerance_mg * units::kMilliG, 10.0 * sig_f);
    const double w_mean_tol = w_tol + 5.0 * o.gyro_bias_sd_degph * units::kDegPerHour +
                              5.0 * Om * (o.gyro_scale_factor_sd_ppm * units::kPpm +
                                          o.gyro_misalignment_sd_arcsec * units::kArcsec);
    const double f_mean_tol = f_tol + 5.0 * std::sqrt(3.0) * o.accel_bias_sd_ug * units::kMicroG +
                              5.0 * g * (o.accel_scale_factor_sd_ppm * units::kPpm +
                                         o.accel_misalignment_sd_arcsec * units::kArcsec);
    Increment inc;
    for (std::size_t k = used.front().a + 1; k <= used.back().b; ++k) {
      MakeIncrement(rec, o.samples, c, k, &inc);
      if (inc.dth.norm() > units::DegToRad(1.0) * inc.dt) motion.turned += inc.dth.cwiseAbs();
    }
    for (const UsedRest& r : used) {
      Eigen::Vector3d wm, fm;
      double T;
      RestMeans(rec, o.samples, c, r, &wm, &fm, &T);
      motion.up.push_back(fm.normalized());
      double dw = 0, df = 0;
      Eigen::Vector3d bw = Eigen::Vector3d::Zero(), bf = Eigen::Vector3d::Zero();
      double bt = 0;
      for (std::size_t k = r.a + 1; k <= r.b; ++k) {
        MakeIncrement(rec, o.samples, c, k, &inc);
        bw += inc.dth;
        bf += inc.dv;
        bt += inc.dt;
        if (bt >= 1.0 || k == r.b) {
          const double s = 1.0 / std::sqrt(bt);  // noise of a block mean relative to its density
          dw = std::max(dw, (bw / bt - wm).norm() - (10.0 * sig_w * s - 10.0 * sig_w));
          df = std::max(df, (bf / bt - fm).norm() - (10.0 * sig_f * s - 10.0 * sig_f));
          bw.setZero();
          bf.setZero();
          bt = 0;
        }
      }
      const std::string where = fmt::format("rest \"{}\" ({:.2f} s to {:.2f} s, samples {} to {})", r.label,
                                            rec.t[r.a], rec.t[r.b], r.a, r.b);
      if (dw > w_tol)
        throw Error(fmt::format("systematic: {} is not at rest: its 1-s mean rate moves by {:.3g} deg/s within it (at "
                                "rest within {:.3g} deg/s); give rests that exclude the motion",
                                where, units::RadToDeg(dw), units::RadToDeg(w_tol)));
      if (df > f_tol)
        throw Error(fmt::format("systematic: {} is not at rest: its 1-s mean specific force moves by {:.3g} mg within "
                                "it (at rest within {:.3g} mg); give rests that exclude the motion",
                                where, df / units::kMilliG, f_tol / units::kMilliG));
      if (wm.norm() > Om + w_mean_tol)
        throw Error(fmt::format("systematic: {} is not at rest: its mean rate is {:.4g} deg/s, not the Earth rate "
                                "({:.4g} deg/h) within the prior's bias and scale factor (1-sigma {:g} deg/h, {:g} ppm); "
                                "give rests that exclude the motion, or, for gyros whose bias is far from the "
                                "prior's (MEMS), a wider prior 1-sigma (--prior-gyro-bias-sd-degph)",
                                where, units::RadToDeg(wm.norm()), units::RadpsToDegph(Om), o.gyro_bias_sd_degph,
                                o.gyro_scale_factor_sd_ppm));
      if (std::abs(fm.norm() - g) > f_mean_tol)
        throw Error(fmt::format("systematic: {} is not at rest: its mean specific force is {:.6g} m/s^2, not gravity "
                                "({:.6g} m/s^2) within the prior's bias and scale factor (1-sigma {:g} ug, {:g} ppm); give "
                                "rests that exclude the motion, or a wider prior 1-sigma (--prior-accel-bias-sd-ug, "
                                "--prior-accel-scale-factor-sd-ppm)",
                                where, fm.norm(), g, o.accel_bias_sd_ug, o.accel_scale_factor_sd_ppm));
    }
  }

  // The site's latitude against the rests (prior calibration, loose).
  const double white_g = prior.gyro.white_noise_density.squaredNorm() / 3.0;
  const double flick_g = 0.664 * prior.gyro.bias_instability.norm() / std::sqrt(3.0) * kFlickerFactor;
  if (o.check_latitude) {
    const LatitudeFit pre = FitLatitude(rec, o.samples, prior, used, white_g, flick_g);
    const double model = site.earth_rate_radps * std::sqrt(std::pow(o.gyro_scale_factor_sd_ppm * units::kPpm, 2) +
                                                           2.0 * std::pow(o.gyro_misalignment_sd_arcsec * units::kArcsec, 2));
    CheckLatitude(pre, site, model, o.latitude_check_sigma, "uncalibrated");
    if (!pre.ok) res.warnings.push_back("latitude not checked: " + pre.why);
  }

  // Passes.
  Engine eng(rec, used, site, prior, o);
  const Layout& L = eng.layout();
  const int nc = L.n_cal;
  ImuModel cur = prior;
  Levers lever = Levers::Zero(), last_lever = lever;
  PassOutput last;
  ImuModel last_cur = cur;
  std::vector<double> first_rms(used.size(), 0.0);
  for (int pass = 1; pass <= o.max_passes; ++pass) {
    PassOutput po = eng.Run(cur, lever, pass);
    if (pass == 1) {
      for (std::size_t r = 0; r < used.size(); ++r) first_rms[r] = po.rests[r].rms_innovation_mps;
      // Observability: what the sequence leaves of each term's prior 1-sigma.
      std::string list;
      int count = 0;
      const Eigen::VectorXd sd = po.trace_sd.back();
      for (int i = 0; i < nc; ++i) {
        const double ratio = sd(i) / eng.prior_sd()(i);
        if (ratio <= o.max_sigma_ratio) continue;
        const Eng e = EngOf(eng.names()[i]);
        list += fmt::format("{}{} (1-sigma {:.3g} {} after the sequence, {:.3g} {} before; {})",
                            count++ ? "; " : "", eng.names()[i], sd(i) * e.scale, e.unit,
                            eng.prior_sd()(i) * e.scale, e.unit, MotionFor(eng.names()[i], motion));
      }
      if (count > 0)
        throw Error(fmt::format("systematic: the sequence does not determine {} term{}: {}. Add that motion to the "
                                "sequence (or accept estimates that stay at the prior with max_sigma_ratio = 1, "
                                "--max-sigma-ratio 1; it is {:g})",
                                count, count > 1 ? "s" : "", list, o.max_sigma_ratio));
      if (po.heading_unseen)
        res.warnings.push_back("the gyros cannot see the horizontal Earth rate at the alignment rest: the initial "
                               "heading is arbitrary and the filter's linearization may be poor");
    }
    double step = 0;
    for (int i = 0; i < nc; ++i)
      step = std::max(step, std::abs(po.x(6 + i)) / std::sqrt(std::max(po.P(6 + i, 6 + i), 1e-300)));
    res.pass_steps.push_back(step);
    res.pass_rms_innovation_mps.push_back(po.dof > 0 ? std::sqrt(po.sum_nu2 / po.dof) : 0.0);
    last_cur = cur;
    last_lever = lever;
    cur = eng.Apply(cur, po.x, false);
    lever = eng.ApplyLevers(lever, po.x);
    last = std::move(po);
    res.passes = pass;
    if (pass >= 2 && step <= o.step_tolerance) {
      res.converged = true;
      break;
    }
  }
  res.termination = res.converged
                        ? fmt::format("CONVERGENCE (largest correction {:.2g} sigma <= {:g} in pass {})",
                                      res.pass_steps.back(), o.step_tolerance, res.passes)
                        : fmt::format("NO CONVERGENCE (largest correction {:.2g} sigma > {:g} after {} passes)",
                                      res.pass_steps.back(), o.step_tolerance, res.passes);
  if (!res.converged) res.warnings.push_back(res.termination);

  // The estimate: the last linearization plus its correction, biases as the mean over the rests.
  res.estimate = eng.Apply(last_cur, last.x, true);
  const Levers lever_est = eng.ApplyLevers(last_lever, last.x);
  res.accel_lever_arms_m.leftCols<2>() = lever_est;
  res.estimate.name = prior.name;
  const Eigen::MatrixXd M = eng.ReportMap();
  res.covariance = M * last.P * M.transpose();
  for (int i = 0; i < nc; ++i) {
    SystematicTerm t;
    t.name = eng.names()[i];
    t.unit = eng.units()[i];
    t.sd = std::sqrt(std::max(res.covariance(i, i), 0.0));
    t.prior_sd = eng.prior_sd()(i);
    const int s = 6 + i;
    auto axis = [&](int base) { return s - base; };
    if (s >= L.bg && s < L.bg + 3) t.value = res.estimate.gyro.bias(axis(L.bg)) / res.estimate.gyro.scale_factor(axis(L.bg));
    else if (s >= L.kg && s < L.kg + 3)
      t.value = res.estimate.gyro.scale_factor(axis(L.kg)) / prior.gyro.scale_factor(axis(L.kg)) - 1.0;
    else if (s >= L.eg && s < L.ba) {
      const auto [a, b] = L.g_pairs[axis(L.eg)];
      t.value = res.estimate.gyro.misalignment(a, b);
    } else if (s >= L.ba && s < L.ba + 3)
      t.value = res.estimate.accel.bias(axis(L.ba)) / res.estimate.accel.scale_factor(axis(L.ba));
    else if (s >= L.ka && s < L.ka + 3)
      t.value = res.estimate.accel.scale_factor(axis(L.ka)) / prior.accel.scale_factor(axis(L.ka)) - 1.0;
    else if (s >= L.ea && s < L.ea + static_cast<int>(L.a_pairs.size())) {
      const auto [a, b] = L.a_pairs[axis(L.ea)];
      t.value = res.estimate.accel.misalignment(a, b);
    } else if (L.k2 >= 0 && s >= L.k2 && s < L.k2 + 3)
      t.value = res.estimate.accel.second_order(axis(L.k2));
    else if (L.lv >= 0 && s >= L.lv && s < L.lv + 6)
      t.value = lever_est(axis(L.lv) % 3, axis(L.lv) / 3);
    res.terms.push_back(t);
  }
  res.trace_t_s = last.trace_t;
  res.trace_sd.resize(static_cast<Eigen::Index>(last.trace_sd.size()), nc);
  for (std::size_t r = 0; r < last.trace_sd.size(); ++r) res.trace_sd.row(static_cast<Eigen::Index>(r)) = last.trace_sd[r].transpose();
  res.rests = last.rests;
  for (std::size_t r = 0; r < used.size(); ++r) {
    res.rests[r].rms_innovation_first_pass_mps = first_rms[r];
    const int m = 3 * res.rests[r].updates;
    if (m > 0 && Chi2PValue(res.rests[r].chi2, m) < 1e-6)
      res.warnings.push_back(fmt::format(
          "rest \"{}\": velocity innovations chi2 = {:.4g} for {} values (p < 1e-6): the IMU may have moved during it, "
          "or the noise specification is too low",
          res.rests[r].label, res.rests[r].chi2, m));
  }
  res.chi2 = last.chi2;
  res.dof = last.dof;
  res.chi2_p_value = Chi2PValue(res.chi2, res.dof);
  res.model_rejected = res.dof > 0 && res.chi2_p_value < 0.01;
  if (res.model_rejected)
    res.warnings.push_back(fmt::format(
        "model check: innovations chi2 = {:.6g} with {} dof (chi2/dof {:.3f}, p = {:.3g}): the velocity errors "
        "exceed what the noise specification and the error model explain (unmodelled terms, drift or motion at rest)",
        res.chi2, res.dof, res.chi2 / res.dof, res.chi2_p_value));
  res.initial_c_b_n = last.c0;
  res.samples = eng.k_end() - eng.k0();
  res.duration_s = rec.t[eng.k_end()] - rec.t[eng.k0()];

  // The latitude again, with the calibration: now tight.
  res.latitude_from_rests_deg = res.latitude_from_rests_sd_deg = kNaN;
  if (o.check_latitude) {
    const LatitudeFit post = FitLatitude(rec, o.samples, res.estimate, used, white_g, flick_g);
    if (post.ok) {
      const double Om = site.earth_rate_radps;
      double var_k = 0, var_e = 0;
      for (const auto& t : res.terms) {
        if (t.name.find("gyro_scale_factor") == 0) var_k = std::max(var_k, t.sd * t.sd);
        if (t.name.find("gyro_misalignment") == 0) var_e = std::max(var_e, t.sd * t.sd);
      }
      const double model = Om * std::sqrt(var_k + 2.0 * var_e);
      res.latitude_from_rests_deg = units::RadToDeg(std::asin(std::clamp(post.s / Om, -1.0, 1.0)));
      res.latitude_from_rests_sd_deg =
          units::RadToDeg(std::sqrt(post.s_sd * post.s_sd + model * model) /
                          (Om * std::max(std::cos(units::DegToRad(res.latitude_from_rests_deg)), 1e-3)));
      CheckLatitude(post, site, model, o.latitude_check_sigma, "calibrated");
    }
  }
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return res;
}

std::string SystematicResult::BriefReport() const {
  auto group = [&](const char* prefix) {
    double m = 0;
    for (const auto& t : terms)
      if (t.name.find(prefix) == 0) m = std::max(m, t.sd);
    const Eng e = EngOf(prefix);
    return fmt::format("{:.3g} {}", m * e.scale, e.unit);
  };
  return fmt::format(
      "systematic: {} rests, {} samples ({:.0f} s), {} pass{}, {}; chi2/dof {:.3f} (p {:.3g}){}; largest 1-sigma: gyro "
      "bias {}, scale factor {}, misalignment {}; accel bias {}, scale factor {}, misalignment {}",
      rests.size(), samples, duration_s, passes, passes == 1 ? "" : "es", converged ? "converged" : "NOT CONVERGED",
      dof > 0 ? chi2 / dof : 0.0, chi2_p_value, model_rejected ? ", MODEL REJECTED" : "", group("gyro_bias"),
      group("gyro_scale_factor"), group("gyro_misalignment"), group("accel_bias"), group("accel_scale_factor"),
      group("accel_misalignment"));
}

std::string SystematicResult::FullReport() const {
  std::string s = BriefReport() + "\n";
  s += fmt::format("frame: {} (their misalignment is lower triangular)\n", ToString(frame));
  s += fmt::format("{:<26} {:>14} {:>12} {:>12}  {}\n", "term", "estimate", "1-sigma", "prior", "unit");
  for (const auto& t : terms) {
    const Eng e = EngOf(t.name);
    double v = t.value * e.scale;
    if (t.name.find("scale_factor") != std::string::npos) v = t.value * 1e6;  // relative to the prior K
    s += fmt::format("{:<26} {:>14.6g} {:>12.4g} {:>12.4g}  {}{}\n", t.name, v, t.sd * e.scale, t.prior_sd * e.scale,
                     e.unit, t.name.find("scale_factor") != std::string::npos ? " (from the prior K)" : "");
  }
  s += fmt::format("passes: {}; largest correction per pass (sigma):", passes);
  for (double x : pass_steps) s += fmt::format(" {:.3g}", x);
  s += fmt::format("\n{}\n", termination);
  if (std::isfinite(latitude_from_rests_deg))
    s += fmt::format("latitude from the rests: {:.4f} +- {:.4f} deg\n", latitude_from_rests_deg,
                     latitude_from_rests_sd_deg);
  s += fmt::format("{:<16} {:>9} {:>9} {:>8} {:>12} {:>12} {:>12}\n", "rest", "start s", "end s", "updates",
                   "rms nu m/s", "predicted", "first pass");
  for (const auto& r : rests)
    s += fmt::format("{:<16} {:>9.2f} {:>9.2f} {:>8} {:>12.3g} {:>12.3g} {:>12.3g}\n", r.label, r.start_s, r.end_s,
                     r.updates, r.rms_innovation_mps, r.rms_predicted_mps, r.rms_innovation_first_pass_mps);
  for (const auto& w : warnings) s += "warning: " + w + "\n";
  return s;
}

CalibrationResult SystematicResult::ToCalibrationResult(const Site& site, const std::string& source) const {
  CalibrationResult out;
  out.method = "systematic";
  out.site = site;
  out.source = source;
  out.warnings = warnings;
  for (Sensor sensor : {Sensor::kGyro, Sensor::kAccel}) {
    const bool gyro = sensor == Sensor::kGyro;
    const std::string prefix = gyro ? "gyro_" : "accel_";
    const TriadModel& m = estimate.triad(sensor);
    TriadCalibration c;
    c.sensor = sensor;
    c.model = "systematic";
    c.scale_factor = m.scale_factor;
    c.bias = m.bias;
    Eigen::Matrix3d E = m.misalignment, E_sd = Eigen::Matrix3d::Zero();
    std::vector<int> idx;  // terms of this triad
    std::vector<double> jac;  // d(counts-unit parameter)/d(term value)
    for (std::size_t i = 0; i < terms.size(); ++i) {
      const std::string& nm = terms[i].name;
      if (nm.rfind(prefix, 0) != 0) continue;
      const std::string what = nm.substr(prefix.size());
      if (what.rfind("lever_arm", 0) == 0) continue;  // not a triad parameter: in state_trace only
      const int a = static_cast<int>(std::string("xyz").find(nm.back()));
      idx.push_back(static_cast<int>(i));
      if (what.rfind("bias", 0) == 0) {
        c.bias_sd(a) = std::abs(m.scale_factor(a)) * terms[i].sd;
        c.parameter_names.push_back(fmt::format("bias_{}", "xyz"[a]));
        jac.push_back(m.scale_factor(a));
      } else if (what.rfind("scale_factor", 0) == 0) {
        c.scale_factor_sd(a) = std::abs(m.scale_factor(a)) * terms[i].sd;
        c.parameter_names.push_back(fmt::format("scale_factor_{}", "xyz"[a]));
        jac.push_back(m.scale_factor(a));
      } else if (what.rfind("misalignment", 0) == 0) {
        const int r = static_cast<int>(std::string("xyz").find(nm[nm.size() - 2]));
        E_sd(r, a) = terms[i].sd;
        c.parameter_names.push_back(fmt::format("misalignment_{}{}", "xyz"[r], "xyz"[a]));
        jac.push_back(1.0);
      } else if (what.rfind("second_order", 0) == 0) {
        if (!c.second_order) {
          c.second_order = m.second_order;
          c.second_order_sd = Eigen::Vector3d::Zero();
        }
        (*c.second_order_sd)(a) = terms[i].sd;
        c.parameter_names.push_back(fmt::format("second_order_{}", "xyz"[a]));
        jac.push_back(1.0);
      }
    }
    c.misalignment = E;
    c.misalignment_sd = E_sd;
    const int k = static_cast<int>(idx.size());
    c.covariance.resize(k, k);
    for (int i = 0; i < k; ++i)
      for (int j = 0; j < k; ++j) c.covariance(i, j) = jac[i] * jac[j] * covariance(idx[i], idx[j]);
    c.status = converged ? CalibrationStatus::kConverged : CalibrationStatus::kNoConvergence;
    if (!converged) c.message = termination;
    c.iterations = passes;
    c.termination = termination;
    for (std::size_t p = 0; p < pass_steps.size(); ++p) {
      IterationTrace it;
      it.rms_norm_error = pass_rms_innovation_mps[p];
      c.trace.push_back(it);
    }
    for (const auto& r : rests) {
      PositionResidual pr;
      pr.label = r.label;
      pr.norm_before = r.rms_innovation_first_pass_mps;
      pr.norm_after = r.rms_innovation_mps;
      pr.sigma = r.rms_predicted_mps;
      pr.extra = r.chi2;
      c.residuals.push_back(pr);
    }
    c.chi2 = chi2;
    c.dof = dof;
    c.chi2_p_value = chi2_p_value;
    c.model_rejected = model_rejected;
    (gyro ? out.gyro : out.accel) = c;
  }
  StateTrace st;
  const int n = static_cast<int>(terms.size());
  st.value.resize(n);
  st.sd.resize(n);
  st.prior_sd.resize(n);
  for (int i = 0; i < n; ++i) {
    st.terms.push_back(terms[i].name);
    st.units.push_back(terms[i].unit);
    st.value(i) = terms[i].value;
    st.sd(i) = terms[i].sd;
    st.prior_sd(i) = terms[i].prior_sd;
  }
  st.t_s = trace_t_s;
  st.sd_vs_time = trace_sd;
  out.state_trace = std::move(st);
  return out;
}

std::string SystematicResult::TraceToJson() const {
  nlohmann::json j;
  j["format"] = "strapcal-systematic-trace";
  j["version"] = 1;
  j["t_s"] = trace_t_s;
  nlohmann::json names = nlohmann::json::array(), unit = nlohmann::json::array();
  for (const auto& t : terms) {
    names.push_back(t.name);
    unit.push_back(t.unit);
  }
  j["terms"] = names;
  j["units"] = unit;
  nlohmann::json sd = nlohmann::json::array();
  for (Eigen::Index r = 0; r < trace_sd.rows(); ++r) {
    nlohmann::json row = nlohmann::json::array();
    for (Eigen::Index c = 0; c < trace_sd.cols(); ++c) row.push_back(trace_sd(r, c));
    sd.push_back(row);
  }
  j["sd"] = sd;
  return j.dump() + "\n";
}

}  // namespace strapcal
