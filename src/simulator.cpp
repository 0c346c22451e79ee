#include "strapcal/simulator.hpp"

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "strapcal/atomic_file.hpp"
#include "strapcal/error.hpp"
#include "strapcal/fixed_text.hpp"
#include "strapcal/orientation.hpp"
#include "strapcal/rng.hpp"
#include "strapcal/units.hpp"

namespace strapcal {
namespace {

constexpr int kGm = 6;  // Gauss-Markov processes for bias instability (T_c 0.32 s to 680 s)

double GmTau(int i) { return std::pow(10.0, -0.5 + i / 1.5); }  // 0.32 s ... 681 s

// std::floor(x) exactly, without the long instruction sequence g++ emits for it
// on baseline x86-64 (no SSE4.1 rounding instruction): truncation, then one step
// down for negative non-integers; the sign is x's (floor(−0) = −0, floor(−0.5) = −1).
double Floor(double x) {
  if (!(std::fabs(x) < 0x1p52)) return std::floor(x);  // already an integer, inf or nan
  const double t = static_cast<double>(static_cast<long long>(x));
  return std::copysign(t - static_cast<double>(t > x), x);
}

// Allan variance of a first-order Gauss-Markov process of unit variance.
double AvarGm(double tau, double T) {
  const double q = tau / T;
  return 2.0 * T / tau * (1.0 - T / (2.0 * tau) * (3.0 - 4.0 * std::exp(-q) + std::exp(-2.0 * q)));
}

// A turn of a procedure step (ProcedureTurn) with its imperfections drawn.
struct TurnMotion {
  bool bell = false;               // minimum-jerk angle, else trapezoidal rate
  double ramp_frac = 0;            // trapezoid: ramp / duration
  double rho = 0, warp_phase = 0;  // rate ripple: time warp u = x + rho/(2 pi m)(sin(2 pi m x + ph) - sin ph)
  int warp_m = 1;
  Eigen::Vector3d wob_amp = Eigen::Vector3d::Zero();    // rad
  Eigen::Vector3d wob_freq = Eigen::Vector3d::Zero();   // Hz
  Eigen::Vector3d wob_phase = Eigen::Vector3d::Zero();  // rad
  Eigen::Vector3d end_error = Eigen::Vector3d::Zero();  // small rotation at the end, body (rad)
  double lift = 0;                 // m
};

// A piece of the timeline: attitude and table rate as functions of time.
struct Segment {
  enum class Kind { kStatic, kSlew, kRotate, kTurn } kind;
  double t0, t1;
  Eigen::Matrix3d c0;          // attitude at t0
  Eigen::Vector3d axis;        // slew: nav axis; rotate: nav or body axis
  bool body_axis = false;
  double angle = 0;            // slew: total angle (rad)
  double rate = 0;             // rotate: constant rate (rad/s)
  double ramp = 0;             // rotate: spin-up time (s)
  int step = -1;               // procedure step
  TurnMotion turn;             // turn: axis is a body axis, angle the commanded angle (rad)
};

// Rotation angle at time tau into a rotate segment with ramps.
double RotateAngle(const Segment& s, double tau, double* rate) {
  const double T = s.t1 - s.t0, r = s.ramp;
  if (tau < r) {
    *rate = s.rate * tau / r;
    return 0.5 * s.rate * tau * tau / r;
  }
  if (tau > T - r) {
    const double u = T - tau;
    *rate = s.rate * u / r;
    return s.rate * (T - r) - 0.5 * s.rate * u * u / r;
  }
  *rate = s.rate;
  return s.rate * (tau - 0.5 * r);
}

// Minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 and its derivative.
double Bell(double u, double* ds) {
  *ds = 30 * u * u * (1 - u) * (1 - u);
  return u * u * u * (10 - 15 * u + 6 * u * u);
}

// exp([w x])^T d/dt exp([w x]) = [J_r(w) wdot x]: the right Jacobian of SO(3).
Eigen::Matrix3d RightJacobian(const Eigen::Vector3d& w) {
  const double a = w.norm();
  Eigen::Matrix3d k;
  k << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  double c1, c2;  // (1 - cos a)/a^2, (a - sin a)/a^3
  if (a < 1e-4) {
    c1 = 0.5 - a * a / 24;
    c2 = 1.0 / 6 - a * a / 120;
  } else {
    c1 = (1 - std::cos(a)) / (a * a);
    c2 = (a - std::sin(a)) / (a * a * a);
  }
  return Eigen::Matrix3d::Identity() - c1 * k + c2 * k * k;
}

// A turn: C(t) = C0 R(axis, angle s(u(x))) exp([w(x) x]), x = (t - t0)/T, with
// w the wobble (zero with zero rate at both ends) plus the end error brought
// in smoothly; the body may be lifted by `lift` and put down (a_n, v_n in ENU).
void EvaluateTurn(const Segment& s, double t, Eigen::Matrix3d* c, Eigen::Vector3d* w_table_b, Eigen::Vector3d* a_n,
                  Eigen::Vector3d* v_n) {
  const TurnMotion& m = s.turn;
  const double T = s.t1 - s.t0;
  const double x = std::clamp((t - s.t0) / T, 0.0, 1.0);
  const double tau = x * T;
  constexpr double k2pi = 2 * units::kPi;
  const double u = x + m.rho / (k2pi * m.warp_m) * (std::sin(k2pi * m.warp_m * x + m.warp_phase) - std::sin(m.warp_phase));
  const double du = 1 + m.rho * std::cos(k2pi * m.warp_m * x + m.warp_phase);
  double prof, dprof;
  if (m.bell) {
    prof = Bell(u, &dprof);
  } else {
    const double r = m.ramp_frac, vp = 1.0 / (1.0 - r);
    if (u < r) {
      prof = vp * u * u / (2 * r);
      dprof = vp * u / r;
    } else if (u > 1 - r) {
      prof = 1 - vp * (1 - u) * (1 - u) / (2 * r);
      dprof = vp * (1 - u) / r;
    } else {
      prof = vp * (u - r / 2);
      dprof = vp;
    }
  }
  const double a = s.angle * prof, a_dot = s.angle * dprof * du / T;
  const double env = std::pow(std::sin(units::kPi * x), 2), denv = units::kPi * std::sin(k2pi * x) / T;
  double db;
  const double b = Bell(x, &db);
  Eigen::Vector3d w = m.end_error * b, w_dot = m.end_error * (db / T);
  for (int j = 0; j < 3; ++j) {
    if (m.wob_amp(j) == 0) continue;
    const double ph = k2pi * m.wob_freq(j) * tau + m.wob_phase(j);
    w(j) += m.wob_amp(j) * env * std::sin(ph);
    w_dot(j) += m.wob_amp(j) * (denv * std::sin(ph) + env * k2pi * m.wob_freq(j) * std::cos(ph));
  }
  const Eigen::Matrix3d W = SmallRotation(w);
  *c = s.c0 * RotationAbout(s.axis, a) * W;
  *w_table_b = W.transpose() * (s.axis * a_dot) + RightJacobian(w) * w_dot;
  *v_n = Eigen::Vector3d(0, 0, m.lift * units::kPi * std::sin(k2pi * x) / T);
  *a_n = Eigen::Vector3d(0, 0, m.lift * 2 * units::kPi * units::kPi * std::cos(k2pi * x) / (T * T));
}

// Attitude C_b^n and table rate in the body frame at time t in segment s.
void Evaluate(const Segment& s, double t, Eigen::Matrix3d* c, Eigen::Vector3d* w_table_b) {
  const double tau = t - s.t0;
  switch (s.kind) {
    case Segment::Kind::kStatic:
      *c = s.c0;
      w_table_b->setZero();
      return;
    case Segment::Kind::kSlew: {
      const double T = s.t1 - s.t0;
      const double x = std::clamp(tau / T, 0.0, 1.0);
      const double frac = 0.5 * (1.0 - std::cos(units::kPi * x));
      const double dfrac = 0.5 * units::kPi / T * std::sin(units::kPi * x);
      *c = RotationAbout(s.axis, frac * s.angle) * s.c0;
      *w_table_b = c->transpose() * (s.axis * (dfrac * s.angle));
      return;
    }
    case Segment::Kind::kRotate: {
      double rate = 0;
      const double a = RotateAngle(s, std::clamp(tau, 0.0, s.t1 - s.t0), &rate);
      if (s.body_axis) {
        *c = s.c0 * RotationAbout(s.axis, a);
        *w_table_b = s.axis * rate;
      } else {
        *c = RotationAbout(s.axis, a) * s.c0;
        *w_table_b = c->transpose() * (s.axis * rate);
      }
      return;
    }
    case Segment::Kind::kTurn: {
      Eigen::Vector3d a_n, v_n;
      EvaluateTurn(s, t, c, w_table_b, &a_n, &v_n);
      return;
    }
  }
}

// True inputs at time t: body rate (rad/s) and specific force (m/s^2), with the
// acceleration and Coriolis terms of a lifted turn.
void TrueInputs(const Segment& s, double t, const Eigen::Vector3d& w_ie_n, const Eigen::Vector3d& f_n,
                Eigen::Vector3d* w_b, Eigen::Vector3d* f_b) {
  Eigen::Matrix3d c;
  Eigen::Vector3d w_table_b;
  if (s.kind == Segment::Kind::kTurn) {
    Eigen::Vector3d a_n, v_n;
    EvaluateTurn(s, t, &c, &w_table_b, &a_n, &v_n);
    *f_b = c.transpose() * (f_n + a_n + 2.0 * w_ie_n.cross(v_n));
  } else {
    Evaluate(s, t, &c, &w_table_b);
    *f_b = c.transpose() * f_n;
  }
  *w_b = c.transpose() * w_ie_n + w_table_b;
}

// Accelerometer outputs (counts) for inputs w_b, f_b at the navigation point
// at time t of segment s: with inner lever arms (column i: accelerometer i's
// place, body frame, m), accelerometer i senses f_b + w x (w x r_i) + dw/dt x r_i
// (dw/dt by a central difference over +-0.1 ms).
Eigen::Vector3d AccelOutputs(const TriadModel& a, const Segment& s, double t, const Eigen::Vector3d& w_b,
                             const Eigen::Vector3d& f_b, const Eigen::Vector3d& w_ie_n, const Eigen::Vector3d& f_n,
                             const Eigen::Matrix3d* levers) {
  if (!levers) return a.Output(f_b, Eigen::Vector3d::Zero());
  constexpr double kEps = 1e-4;
  Eigen::Vector3d w0, w1, unused;
  TrueInputs(s, t - kEps, w_ie_n, f_n, &w0, &unused);
  TrueInputs(s, t + kEps, w_ie_n, f_n, &w1, &unused);
  const Eigen::Vector3d wdot = (w1 - w0) / (2.0 * kEps);
  Eigen::Vector3d out;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d r = levers->col(i);
    out(i) = a.Output(f_b + w_b.cross(w_b.cross(r)) + wdot.cross(r), Eigen::Vector3d::Zero())(i);
  }
  return out;
}

// Mean ideal outputs (counts) over [t0, t1]: 3-point Gauss-Legendre on each
// piece between segment boundaries, exact for the smooth motion within a
// segment to the order that matters (the K2 term is not linear in u). `si`
// is the segment holding t0 (advanced as t0 moves on).
void MeanOutputs(const std::vector<Segment>& segs, std::size_t si, double t0, double t1, const ImuModel& m,
                 const Eigen::Vector3d& w_ie_n, const Eigen::Vector3d& f_n, Eigen::Vector3d out[2],
                 const Eigen::Matrix3d* levers) {
  static const double kX[3] = {-std::sqrt(0.6), 0.0, std::sqrt(0.6)};
  static const double kW[3] = {5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0};
  out[0].setZero();
  out[1].setZero();
  double a = t0;
  while (a < t1) {
    while (si + 1 < segs.size() && a >= segs[si].t1) ++si;
    const double b = si + 1 < segs.size() ? std::min(t1, segs[si].t1) : t1;
    const double h = b - a;
    if (h <= 0) break;
    for (int q = 0; q < 3; ++q) {
      Eigen::Vector3d w_b, f_b;
      TrueInputs(segs[si], a + 0.5 * h * (1.0 + kX[q]), w_ie_n, f_n, &w_b, &f_b);
      const double wq = 0.5 * kW[q] * h / (t1 - t0);
      out[0] += wq * m.gyro.Output(w_b, f_b);
      out[1] += wq * AccelOutputs(m.accel, segs[si], a + 0.5 * h * (1.0 + kX[q]), w_b, f_b, w_ie_n, f_n, levers);
    }
    a = b;
  }
}

// Per-channel stochastic error in input units: white + bias instability + random walk.
class ChannelNoise {
 public:
  ChannelNoise(double white_density, double bias_instability, double random_walk, double dt, Rng rng)
      : rng_(rng), dt_(dt) {
    white_sd_ = white_density / std::sqrt(dt);
    rw_sd_ = random_walk * std::sqrt(dt);
    if (bias_instability > 0) {
      const double sigma = 0.664 * bias_instability / GaussMarkovSumPlateau();
      for (int i = 0; i < kGm; ++i) {
        const double T = GmTau(i);
        // Long correlation times need no per-sample update: hold for T/200.
        every_[i] = std::max<long>(1, static_cast<long>(T / 200.0 / dt));
        const double h = every_[i] * dt;
        phi_[i] = std::exp(-h / T);
        q_[i] = sigma * std::sqrt(1.0 - phi_[i] * phi_[i]);
        x_[i] = sigma * Gaussian();  // stationary start
      }
      gm_ = true;
    }
  }
  /// Sample k's error; called for k = 0, 1, 2, … in turn.
  double Next() {
    double e = 0;
    if (gm_)
      for (int i = 0; i < kGm; ++i) {
        if (wait_[i]-- == 0) {  // k % every_[i] == 0, without a division per process and sample
          x_[i] = phi_[i] * x_[i] + q_[i] * Gaussian();
          wait_[i] = every_[i] - 1;
        }
        e += x_[i];
      }
    if (rw_sd_ > 0) {
      e += rw_;
      rw_ += rw_sd_ * Gaussian();
    }
    slow_ = e;
    if (white_sd_ > 0) e += white_sd_ * Gaussian();
    return e;
  }
  /// The bias-instability and random-walk part of the last sample (unit).
  double slow() const { return slow_; }

 private:
  // The channel's stream of rng_.Gaussian() values, drawn kBuffer at a time.
  double Gaussian() {
    if (next_ == kBuffer) {
      rng_.Gaussians(buffer_.data(), kBuffer);
      next_ = 0;
    }
    return buffer_[next_++];
  }
  static constexpr std::size_t kBuffer = 256;
  std::array<double, kBuffer> buffer_{};
  std::size_t next_ = kBuffer;
  Rng rng_;
  double dt_;
  double white_sd_ = 0, rw_sd_ = 0, rw_ = 0, slow_ = 0;
  bool gm_ = false;
  std::array<double, kGm> x_{}, phi_{}, q_{};
  std::array<long, kGm> every_{}, wait_{};  // update every every_ samples; wait_ samples to the next
};

}  // namespace

struct SimulationNoiseState {
  std::vector<ChannelNoise> noise;  // gyro x, y, z, accel x, y, z; empty until drawn
  std::array<double, 6> carry{};    // quantization remainder (counts; counts·s for increments)
  double dt = 0;                    // sample interval it was drawn for (s)
  NoiseSample last;
};

std::shared_ptr<SimulationNoiseState> MakeNoiseState() { return std::make_shared<SimulationNoiseState>(); }

NoiseSample LastNoiseSample(const SimulationNoiseState& state) { return state.last; }

const char* ToString(SampleOutput o) { return o == SampleOutput::kIncrements ? "increments" : "rates"; }

SampleOutput ParseSampleOutput(const std::string& word) {
  if (word == "rates") return SampleOutput::kRates;
  if (word == "increments") return SampleOutput::kIncrements;
  throw UsageError(fmt::format("unknown sample output \"{}\"; expected rates or increments", word));
}

std::vector<GaussMarkovComponent> BiasInstabilityComponents(double B) {
  std::vector<GaussMarkovComponent> out;
  if (!(B > 0)) return out;
  const double sigma = 0.664 * B / GaussMarkovSumPlateau();
  for (int i = 0; i < kGm; ++i) out.push_back({GmTau(i), sigma});
  return out;
}

double GaussMarkovSumPlateau() {
  // Geometric mean of the ADEV of the sum over 3 s ... 300 s.
  static const double plateau = [] {
    double acc = 0;
    int n = 0;
    for (double lt = std::log10(3.0); lt <= std::log10(300.0) + 1e-12; lt += 0.05, ++n) {
      double avar = 0;
      for (int i = 0; i < kGm; ++i) avar += AvarGm(std::pow(10.0, lt), GmTau(i));
      acc += 0.5 * std::log(avar);
    }
    return std::exp(acc / n);
  }();
  return plateau;
}

double BiasInstabilityWindowSd(double B, double T) {
  const double sigma = 0.664 * B / GaussMarkovSumPlateau();
  double var = 0;
  for (int i = 0; i < kGm; ++i) {
    const double r = GmTau(i) / T;
    var += 2.0 * sigma * sigma * r * (1.0 - r * (1.0 - std::exp(-1.0 / r)));
  }
  return std::sqrt(var);
}

namespace {

// A turn segment from the current true attitude, with its imperfections drawn.
Segment TurnSegment(const ProcedureTurn& pt, double t, const Eigen::Matrix3d& cur, double placement_error_deg,
                    Rng& rng) {
  Segment s{Segment::Kind::kTurn, t, t + pt.duration_s, cur, Eigen::Vector3d::UnitZ(), true, pt.angle_rad, 0, 0, -1, {}};
  s.axis = pt.frame == "body" ? pt.axis : Eigen::Vector3d(cur.transpose() * pt.axis);
  TurnMotion& m = s.turn;
  m.bell = pt.profile == "bell";
  m.ramp_frac = m.bell ? 0.0 : pt.ramp_s / pt.duration_s;
  const double miss = units::DegToRad(pt.angle_error_deg > 0 ? pt.angle_error_deg : placement_error_deg);
  for (int j = 0; j < 3; ++j) m.end_error(j) = miss * rng.Gaussian();
  if (pt.heading_only) {  // the end error is a body-frame rotation: keep its part about the vertical
    const Eigen::Matrix3d c_end = pt.frame == "body" ? Eigen::Matrix3d(cur * Eigen::AngleAxisd(pt.angle_rad, pt.axis))
                                                     : Eigen::Matrix3d(Eigen::AngleAxisd(pt.angle_rad, pt.axis) * cur);
    const Eigen::Vector3d up_b = c_end.transpose() * Eigen::Vector3d::UnitZ();
    m.end_error = up_b.dot(m.end_error) * up_b;
  }
  m.rho = pt.rate_irregularity;
  m.warp_m = 1 + static_cast<int>(rng.Uniform() * 2.0);
  m.warp_phase = 2 * units::kPi * rng.Uniform();
  for (int j = 0; j < 3; ++j) {
    m.wob_amp(j) = units::DegToRad(pt.wobble_deg);
    m.wob_freq(j) = 0.7 + 1.3 * rng.Uniform();  // 0.7 to 2 Hz: a hand's tremor and corrections
    m.wob_phase(j) = 2 * units::kPi * rng.Uniform();
  }
  m.lift = pt.lift_m;
  return s;
}

}  // namespace

const char* ToString(TemperatureProfile p) {
  switch (p) {
    case TemperatureProfile::kNone: return "none";
    case TemperatureProfile::kConstant: return "constant";
    case TemperatureProfile::kSoak: return "soak";
    case TemperatureProfile::kRamp: return "ramp";
    case TemperatureProfile::kCycle: return "cycle";
  }
  return "?";
}

TemperatureProfile ParseTemperatureProfile(const std::string& w) {
  for (auto p : {TemperatureProfile::kNone, TemperatureProfile::kConstant, TemperatureProfile::kSoak,
                 TemperatureProfile::kRamp, TemperatureProfile::kCycle})
    if (w == ToString(p)) return p;
  throw UsageError(fmt::format("unknown temperature profile \"{}\"; expected none, constant, soak, ramp or cycle", w));
}

std::string SimulationOptions::Validate() const {
  if (!(temperature_c >= -60 && temperature_c <= 125))
    return fmt::format("invalid option: temperature = {} (deg C); expected -60 to 125", temperature_c);
  if (!(std::abs(ramp_c_per_min) <= 10))
    return fmt::format("invalid option: ramp = {} (deg C per min); expected at most 10 in magnitude", ramp_c_per_min);
  if (!(dwell_s > 0) || !std::isfinite(dwell_s)) return fmt::format("invalid option: dwell = {} (s); expected a finite number > 0", dwell_s);
  if (!(rate_hz >= 0.01) || rate_hz > 100000)
    return fmt::format("invalid option: rate = {} (Hz); expected 0.01 <= rate <= 100000", rate_hz);
  if (dwell_s * rate_hz < 2)
    return fmt::format("invalid option: dwell = {} (s) at rate = {} (Hz) holds {:.3g} samples; expected at least 2",
                       dwell_s, rate_hz, dwell_s * rate_hz);
  if (!(slew_rate_deg_s > 0)) return fmt::format("invalid option: slew rate = {} (deg/s); expected > 0", slew_rate_deg_s);
  if (!(placement_error_deg >= 0) || placement_error_deg > 30)
    return fmt::format("invalid option: placement error = {} (deg); expected 0 to 30", placement_error_deg);
  if (!(min_slew_s >= 0) || !(spin_up_s > 0)) return "invalid option: slew and spin-up times must be positive (s)";
  if (!accel_lever_arms_m.allFinite() || accel_lever_arms_m.cwiseAbs().maxCoeff() > 1.0)
    return fmt::format("invalid option: accelerometer lever arm of {:g} m; expected finite values of at most 1 m "
                       "(1000 mm) in magnitude",
                       accel_lever_arms_m.allFinite() ? accel_lever_arms_m.cwiseAbs().maxCoeff() : NAN);
  return "";
}

Session Simulate(const ImuPreset& imu, const Procedure& proc, const Site& site, const SimulationOptions& opt,
                 const SampleSink& sink, SimulationTruth* truth) {
  if (const std::string err = opt.Validate(); !err.empty()) throw UsageError(err);
  if (proc.steps.empty()) throw Error("procedure \"" + proc.name + "\" has no steps");
  for (const auto& st : proc.steps)
    if (st.duration_s < 0)
      throw UsageError(fmt::format("step \"{}\": negative dwell {} s", st.label, st.duration_s));

  Rng rng(opt.seed);
  Rng place_rng = rng.Split(100);
  Rng turn_rng(opt.seed ^ 0x7475726e5eedULL);  // own stream: procedures without turns keep their bytes
  const double sd_place = units::DegToRad(opt.placement_error_deg);

  Session session;
  session.site = site;
  session.sample_rate_hz = opt.rate_hz;
  session.imu_name = imu.nominal.name;
  session.procedure = proc.name;
  session.nominal = imu.nominal;
  SimulationTruth tr;
  tr.imu = imu.truth;
  tr.site = site;
  tr.seed = opt.seed;
  tr.output = opt.output;
  tr.temperature_profile = opt.temperature_profile;
  tr.gyro_thermal = imu.gyro_thermal;
  tr.accel_thermal = imu.accel_thermal;
  const bool thermal = opt.temperature_profile != TemperatureProfile::kNone;
  const bool cycle = opt.temperature_profile == TemperatureProfile::kCycle;
  const double ramp_c_per_s =
      opt.temperature_profile == TemperatureProfile::kRamp || cycle ? opt.ramp_c_per_min / 60.0 : 0.0;
  double temp_sum = 0;
  tr.temperature_min_c = tr.temperature_max_c = thermal ? opt.temperature_c : 0.0;

  // Build the timeline.
  std::vector<Segment> segs;
  double t = 0;
  Eigen::Matrix3d cur;
  bool have_cur = false;
  auto slew_to = [&](const Eigen::Matrix3d& target) {
    if (!have_cur) {
      cur = target;
      have_cur = true;
      return;
    }
    const Eigen::AngleAxisd aa(Eigen::Matrix3d(target * cur.transpose()));
    const double angle = aa.angle();
    if (angle < 1e-12) return;
    const double T = std::max(opt.min_slew_s, 1.5 * units::RadToDeg(angle) / opt.slew_rate_deg_s);
    segs.push_back({Segment::Kind::kSlew, t, t + T, cur, aa.axis(), false, angle, 0, 0, -1, {}});
    t += T;
    cur = target;
  };
  Eigen::Matrix3d prev_cmd = Eigen::Matrix3d::Zero();
  Eigen::Vector3d dtheta = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < proc.steps.size(); ++i) {
    const ProcedureStep& st = proc.steps[i];
    // A step at the same commanded attitude as the one before (a rotation after
    // its static dwell, the -w run after the +w run) keeps the mounting: same error.
    // Named draws, z first: the order of a constructor's arguments is unspecified (g++ and clang
    // differ), and this is the order of the files written so far (g++).
    const double dz = place_rng.Gaussian(), dy = place_rng.Gaussian(), dx = place_rng.Gaussian();
    Eigen::Vector3d draw(sd_place * dx, sd_place * dy, sd_place * dz);
    if ((st.c_b_n - prev_cmd).norm() > 1e-9) dtheta = draw;
    prev_cmd = st.c_b_n;
    Eigen::Matrix3d c_true = SmallRotation(dtheta) * st.c_b_n;
    if (st.kind == ProcedureStep::Kind::kStatic && st.turn) {
      if (!have_cur || i == 0 || proc.steps[i - 1].kind != ProcedureStep::Kind::kStatic)
        throw Error(fmt::format("step \"{}\": a turn must follow a static step", st.label));
      if (const std::string bad = ValidateTurn(*st.turn); !bad.empty())
        throw UsageError(fmt::format("step \"{}\": {}", st.label, bad));
      segs.push_back(TurnSegment(*st.turn, t, cur, opt.placement_error_deg, turn_rng));
      t = segs.back().t1;
      Eigen::Matrix3d c_end;
      Eigen::Vector3d w_dummy;
      Evaluate(segs.back(), segs.back().t1, &c_end, &w_dummy);
      cur = c_end;
      // The mounting of a later step at this commanded attitude is where the turn left it.
      const Eigen::AngleAxisd miss(Eigen::Matrix3d(c_end * st.c_b_n.transpose()));
      dtheta = miss.angle() * miss.axis();
      c_true = c_end;
    }
    tr.labels.push_back(st.label);
    tr.c_b_n_true.push_back(c_true);
    slew_to(c_true);
    if (st.kind == ProcedureStep::Kind::kStatic) {
      const double d = st.duration_s > 0 ? st.duration_s : opt.dwell_s;
      segs.push_back({Segment::Kind::kStatic, t, t + d, cur, Eigen::Vector3d::UnitZ(), false, 0, 0, 0,
                      static_cast<int>(i), {}});
      SessionPosition p;
      p.label = st.label;
      p.c_b_n = st.c_b_n;
      p.orientation = LettersFromOrientation(st.c_b_n, 1e-9).value_or("");
      p.start_s = t;
      p.end_s = t + d;
      session.positions.push_back(p);
      t += d;
    } else {
      const double ramp = opt.spin_up_s;
      const double T_const = st.turns * 2.0 * units::kPi / std::abs(st.rate_radps);
      Segment s{Segment::Kind::kRotate, t, t + T_const + 2 * ramp, cur, st.axis.normalized(), st.frame == "body",
                0, st.rate_radps, ramp, static_cast<int>(i), {}};
      segs.push_back(s);
      SessionRotation r;
      r.label = st.label;
      r.frame = st.frame;
      r.axis = st.axis.normalized();
      r.rate_radps = st.rate_radps;
      r.turns = st.turns;
      r.c_b_n_start = st.c_b_n;
      r.orientation = LettersFromOrientation(st.c_b_n, 1e-9).value_or("");
      r.start_s = t + ramp;
      r.end_s = t + ramp + T_const;
      session.rotations.push_back(r);
      double dummy;
      const double total = RotateAngle(s, s.t1 - s.t0, &dummy);
      cur = s.body_axis ? Eigen::Matrix3d(cur * RotationAbout(s.axis, total))
                        : Eigen::Matrix3d(RotationAbout(s.axis, total) * cur);
      t = s.t1;
    }
  }
  const double t_end = t;
  // A ramp is checked where it ends as well as where it starts: the same range
  // (a cycle turns back at the middle, so its farthest point is there).
  const double t_far = cycle ? 0.5 * t_end : t_end;
  if (const double end_c = opt.temperature_c + ramp_c_per_s * t_far; !(end_c >= -60 && end_c <= 125))
    throw UsageError(fmt::format("invalid option: the {} from {:g} deg C at {:g} deg C per min reaches {:.1f} deg C at "
                                 "{} of the {:.0f} s procedure; expected -60 to 125: give a slower "
                                 "--ramp-c-per-min or a start --temperature-c further from the limit",
                                 cycle ? "cycle" : "ramp", opt.temperature_c, opt.ramp_c_per_min, end_c,
                                 cycle ? "the middle" : "the end", t_end));

  // Noise per channel: gyro x, y, z, accel x, y, z.
  const double dt = 1.0 / opt.rate_hz;
  SimulationNoiseState local;  // a state of this call only, unless the caller shares one
  SimulationNoiseState& ns = opt.noise_state ? *opt.noise_state : local;
  const bool fresh = ns.noise.empty();
  if (!fresh && ns.dt != dt)
    throw UsageError(fmt::format("a continued noise state was drawn at {} Hz, not {} Hz", 1.0 / ns.dt, opt.rate_hz));
  for (int ch = 0; ch < 6; ++ch) {
    const TriadModel& m = ch < 3 ? imu.truth.gyro : imu.truth.accel;
    const int i = ch % 3;
    Rng ch_rng = rng.Split(ch);  // drawn also when continuing: the streams after it keep their seeds
    if (fresh) ns.noise.emplace_back(m.white_noise_density(i), m.bias_instability(i), m.random_walk(i), dt, ch_rng);
  }
  ns.dt = dt;
  std::vector<ChannelNoise>& noise = ns.noise;
  std::array<double, 6>& carry = ns.carry;
  const bool track = opt.noise_state != nullptr;
  Rng temp_rng = rng.Split(200);
  std::array<double, 6> drift_sum{};  // stochastic bias over static dwells (counts)
  std::array<double, 6> thermal_bias_sum{};  // thermal bias over static dwells (counts)
  long drift_n = 0;
  const Eigen::Vector3d w_ie_n = site.EarthRateEnu();
  const Eigen::Vector3d f_n = site.SpecificForceEnu();
  const long n_samples = static_cast<long>(std::floor(t_end * opt.rate_hz));
  std::size_t si = 0;
  const bool increments = opt.output == SampleOutput::kIncrements;
  const Eigen::Matrix3d* levers = opt.accel_lever_arms_m.isZero(0.0) ? nullptr : &opt.accel_lever_arms_m;
  tr.accel_lever_arms_m = opt.accel_lever_arms_m;
  Eigen::Vector3d exact[2];                  // outputs without noise (counts)
  std::size_t exact_si = segs.size();        // static segment whose outputs `exact` holds
  for (long k = 0; k < n_samples; ++k) {
    const double tk = k * dt;
    while (si + 1 < segs.size() && tk >= segs[si].t1) ++si;
    bool in_dwell;
    if (increments) {
      // Interval (tk, tk + dt]: the mean output over it, later times dt.
      MeanOutputs(segs, si, tk, tk + dt, imu.truth, w_ie_n, f_n, exact, levers);
      in_dwell = segs[si].kind == Segment::Kind::kStatic && tk >= segs[si].t0 && tk + dt <= segs[si].t1 + 1e-9 * dt;
    } else {
      if (segs[si].kind != Segment::Kind::kStatic || si != exact_si) {  // constant over a static dwell
        Eigen::Vector3d w_b, f_b;
        TrueInputs(segs[si], tk, w_ie_n, f_n, &w_b, &f_b);
        exact[0] = imu.truth.gyro.Output(w_b, f_b);
        exact[1] = AccelOutputs(imu.truth.accel, segs[si], tk, w_b, f_b, w_ie_n, f_n, levers);
        exact_si = segs[si].kind == Segment::Kind::kStatic ? si : segs.size();
      }
      in_dwell = segs[si].kind == Segment::Kind::kStatic && tk >= segs[si].t0 && tk < segs[si].t1;
    }
    Eigen::Vector3d out[2] = {exact[0], exact[1]};
    // The true temperature at the sample (increments: the middle of its interval).
    // A cycle turns back at the middle of the session (its rate changes sign there).
    const double t_temp = increments ? tk + 0.5 * dt : tk;
    const bool down = cycle && t_temp > 0.5 * t_end;
    const double rate_k = down ? -ramp_c_per_s : ramp_c_per_s;
    const double temp_true = opt.temperature_c + ramp_c_per_s * (down ? t_end - t_temp : t_temp);
    if (thermal) {
      out[0] = imu.gyro_thermal.Apply(out[0], imu.truth.gyro.bias, temp_true, rate_k);
      out[1] = imu.accel_thermal.Apply(out[1], imu.truth.accel.bias, temp_true, rate_k);
      temp_sum += temp_true;
      tr.temperature_min_c = std::min(tr.temperature_min_c, temp_true);
      tr.temperature_max_c = std::max(tr.temperature_max_c, temp_true);
      if (in_dwell)
        for (int i = 0; i < 3; ++i) {  // what the thermal terms add to the bias there (counts)
          const double d = temp_true - imu.gyro_thermal.reference_c;
          thermal_bias_sum[i] += imu.gyro_thermal.bias_per_c(i) * d + imu.gyro_thermal.bias_per_c2(i) * d * d +
                                 imu.gyro_thermal.bias_per_c_per_s(i) * rate_k;
          const double da = temp_true - imu.accel_thermal.reference_c;
          thermal_bias_sum[i + 3] += imu.accel_thermal.bias_per_c(i) * da + imu.accel_thermal.bias_per_c2(i) * da * da;
        }
    }
    drift_n += in_dwell;
    for (int ch = 0; ch < 6; ++ch) {
      const TriadModel& m = ch < 3 ? imu.truth.gyro : imu.truth.accel;
      const int i = ch % 3;
      const double e = m.scale_factor(i) * noise[ch].Next();
      if (in_dwell) drift_sum[ch] += m.scale_factor(i) * noise[ch].slow();
      double y = out[ch / 3](i) + e;
      if (increments) y *= dt;  // counts·s over the interval
      const double q = m.quantization_counts(i);
      if (q == 1.0) {  // the same as below: y / 1 and c_out * 1 are exact
        const double s = y + carry[ch];
        const double c_out = Floor(s + 0.5);
        carry[ch] = s - c_out;
        y = c_out;
      } else if (q > 0) {
        // Pulse output with remainder carry: the running sum stays exact.
        const double s = y / q + carry[ch];
        const double c_out = Floor(s + 0.5);
        carry[ch] = s - c_out;
        y = c_out * q;
      }
      out[ch / 3](i) = y;
    }
    if (track) {
      for (int i = 0; i < 3; ++i) {
        ns.last.gyro_drift(i) = imu.truth.gyro.scale_factor(i) * noise[i].slow();
        ns.last.accel_drift(i) = imu.truth.accel.scale_factor(i) * noise[i + 3].slow();
      }
      ns.last.static_step = in_dwell ? segs[si].step : -1;
    }
    const double temp = thermal ? temp_true + 0.01 * temp_rng.Gaussian()
                        : opt.temperature ? 25.0 + 2.0 * (1.0 - std::exp(-tk / 1800.0)) + 0.01 * temp_rng.Gaussian()
                                          : 0.0;
    sink(increments ? tk + dt : tk, out[0], out[1], temp);
  }
  tr.gyro_session_bias = imu.truth.gyro.bias;
  tr.accel_session_bias = imu.truth.accel.bias;
  if (drift_n > 0)
    for (int i = 0; i < 3; ++i) {
      tr.gyro_session_bias(i) += drift_sum[i] / drift_n;
      tr.accel_session_bias(i) += drift_sum[i + 3] / drift_n;
      tr.gyro_session_bias(i) += thermal_bias_sum[i] / drift_n;
      tr.accel_session_bias(i) += thermal_bias_sum[i + 3] / drift_n;
    }
  if (thermal && n_samples > 0) tr.temperature_mean_c = temp_sum / n_samples;
  if (truth) *truth = tr;
  return session;
}

std::string TruthToJson(const SimulationTruth& t, const std::string& procedure_name) {
  nlohmann::json j;
  j["format"] = "strapcal-truth";
  j["version"] = 1;
  j["imu"] = t.imu.name;
  j["procedure"] = procedure_name;
  j["seed"] = t.seed;
  if (t.output == SampleOutput::kIncrements) j["samples"] = ToString(t.output);
  j["site"] = {{"latitude_deg", t.site.latitude_deg},
               {"height_m", t.site.height_m},
               {"gravity_mps2", t.site.gravity_mps2},
               {"earth_rate_radps", t.site.earth_rate_radps}};
  j["units"] = {{"gyro_scale_factor", "counts per rad/s"}, {"accel_scale_factor", "counts per m/s^2"},
                {"bias", "counts"}, {"misalignment", "rad"}, {"white_noise_density", "rad/s/sqrt(Hz); m/s^2/sqrt(Hz)"},
                {"bias_instability", "rad/s; m/s^2"}, {"random_walk", "rad/s/sqrt(s); m/s^2/sqrt(s)"}};
  j["gyro"] = nlohmann::json::parse(TriadToJson(t.imu.gyro));
  j["accel"] = nlohmann::json::parse(TriadToJson(t.imu.accel));
  // White noise averages out; what a static calibration of this session sees is this.
  j["gyro"]["session_bias"] = {t.gyro_session_bias(0), t.gyro_session_bias(1), t.gyro_session_bias(2)};
  j["accel"]["session_bias"] = {t.accel_session_bias(0), t.accel_session_bias(1), t.accel_session_bias(2)};
  if (t.temperature_profile != TemperatureProfile::kNone) {
    j["temperature"] = {{"profile", ToString(t.temperature_profile)},
                        {"mean_c", t.temperature_mean_c},
                        {"min_c", t.temperature_min_c},
                        {"max_c", t.temperature_max_c}};
    for (const char* name : {"gyro", "accel"}) {
      const TriadThermalTruth& th = name[0] == 'g' ? t.gyro_thermal : t.accel_thermal;
      auto v = [](const Eigen::Vector3d& x) { return nlohmann::json::array({x(0), x(1), x(2)}); };
      j[name]["thermal"] = {{"reference_c", th.reference_c},
                            {"bias_counts_per_c", v(th.bias_per_c)},
                            {"bias_counts_per_c2", v(th.bias_per_c2)},
                            {"scale_factor_ppm_per_c", v(th.scale_factor_ppm_per_c)},
                            {"scale_factor_ppm_per_c2", v(th.scale_factor_ppm_per_c2)}};
      if (name[0] == 'g') j[name]["thermal"]["bias_counts_per_c_per_s"] = v(th.bias_per_c_per_s);
    }
  }
  if (!t.accel_lever_arms_m.isZero(0.0)) {
    nlohmann::json la;
    for (int i = 0; i < 3; ++i)
      la[std::string(1, "xyz"[i])] = {t.accel_lever_arms_m(0, i), t.accel_lever_arms_m(1, i), t.accel_lever_arms_m(2, i)};
    j["accel_lever_arms_m"] = la;  // position of each accelerometer from the navigation point (body frame, m)
  }
  nlohmann::json att = nlohmann::json::array();
  for (std::size_t i = 0; i < t.labels.size(); ++i) {
    const Eigen::Vector4d q = QuaternionFromOrientation(t.c_b_n_true[i]);
    att.push_back({{"label", t.labels[i]}, {"quaternion", {q(0), q(1), q(2), q(3)}}});
  }
  j["true_attitudes"] = att;
  return j.dump(2) + "\n";
}

Session SimulateToDirectory(const ImuPreset& imu, const Procedure& procedure, const Site& site,
                            const SimulationOptions& options, const std::string& dir, SimulationTruth* truth_out) {
  namespace fs = std::filesystem;
  if (const std::string err = options.Validate(); !err.empty()) throw UsageError(err);
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec || !fs::is_directory(dir)) throw Error(fmt::format("{}: cannot create the output directory: {}", dir, ec.message()));
  AtomicFile csv(dir + "/imu.csv");
  // Lines go into a buffer written in 2 MiB pieces; numbers by fixed_text.hpp
  // (the characters of fmt's {:.6f}, {} and {:.4f}, at a fraction of the cost).
  std::vector<char> buf(std::size_t{1} << 21);
  std::size_t used = 0;
  const bool increments = options.output == SampleOutput::kIncrements;
  const bool thermal = options.temperature_profile != TemperatureProfile::kNone;
  const std::string header =
      fmt::format("{}{}\n", increments ? "t,dtheta_x,dtheta_y,dtheta_z,dv_x,dv_y,dv_z" : "t,gx,gy,gz,ax,ay,az",
                  options.temperature || thermal ? ",temp_c" : "");
  csv.Write(header);
  const bool qg = (imu.truth.gyro.quantization_counts.array() == 1.0).all();
  const bool qa = (imu.truth.accel.quantization_counts.array() == 1.0).all();
  constexpr std::size_t kLineRoom = 8 * 400;  // 8 numbers, each within AppendFixed's worst case
  // Increments that are not whole counts keep 10 significant digits (counts·s).
  auto append_value = [&](char* p, double v, bool integer) {
    if (integer) return AppendInteger(p, static_cast<long long>(v));
    if (increments) return fmt::format_to_n(p, 32, "{:.10g}", v).out;
    return AppendFixed(p, v, 4);
  };
  SimulationTruth truth;
  Session s = Simulate(
      imu, procedure, site, options,
      [&](double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a, double temp) {
        if (buf.size() - used < kLineRoom) {
          csv.Write(std::string_view(buf.data(), used));
          used = 0;
        }
        char* p = buf.data() + used;
        p = AppendFixed(p, t, 6);
        for (const Eigen::Vector3d* v : {&g, &a})
          for (int i = 0; i < 3; ++i) {
            *p++ = ',';
            p = append_value(p, (*v)(i), v == &g ? qg : qa);
          }
        if (options.temperature || thermal) {
          *p++ = ',';
          p = AppendFixed(p, temp, 3);
        }
        *p++ = '\n';
        used = static_cast<std::size_t>(p - buf.data());
      },
      &truth);
  csv.Write(std::string_view(buf.data(), used));
  WriteFileAtomic(dir + "/truth.json", TruthToJson(truth, procedure.name));
  SaveSession(s, dir + "/session.json");
  csv.Commit();
  if (truth_out) *truth_out = truth;
  return s;
}

double EstimatedDuration(const Procedure& procedure, const SimulationOptions& options) {
  double t = 0;
  for (const auto& st : procedure.steps) {
    if (st.kind == ProcedureStep::Kind::kRotate)
      t += std::abs(st.turns) * 2 * units::kPi / std::max(std::abs(st.rate_radps), 1e-300) + 2 * options.spin_up_s;
    else
      t += st.duration_s > 0 ? st.duration_s : options.dwell_s;
    if (st.turn) t += st.turn->duration_s;
    t += std::max(options.min_slew_s, 180.0 / options.slew_rate_deg_s);  // the longest slew to it
  }
  return t;
}

}  // namespace strapcal
