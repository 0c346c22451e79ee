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

// A piece of the timeline: attitude and table rate as functions of time.
struct Segment {
  enum class Kind { kStatic, kSlew, kRotate } kind;
  double t0, t1;
  Eigen::Matrix3d c0;          // attitude at t0
  Eigen::Vector3d axis;        // slew: nav axis; rotate: nav or body axis
  bool body_axis = false;
  double angle = 0;            // slew: total angle (rad)
  double rate = 0;             // rotate: constant rate (rad/s)
  double ramp = 0;             // rotate: spin-up time (s)
  int step = -1;               // procedure step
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

std::string SimulationOptions::Validate() const {
  if (!(dwell_s > 0)) return fmt::format("invalid option: dwell = {} (s); expected > 0", dwell_s);
  if (!(rate_hz > 0) || rate_hz > 100000) return fmt::format("invalid option: rate = {} (Hz); expected 0 < rate <= 100000", rate_hz);
  if (!(slew_rate_deg_s > 0)) return fmt::format("invalid option: slew rate = {} (deg/s); expected > 0", slew_rate_deg_s);
  if (!(placement_error_deg >= 0) || placement_error_deg > 30)
    return fmt::format("invalid option: placement error = {} (deg); expected 0 to 30", placement_error_deg);
  if (!(min_slew_s >= 0) || !(spin_up_s > 0)) return "invalid option: slew and spin-up times must be positive (s)";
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
    segs.push_back({Segment::Kind::kSlew, t, t + T, cur, aa.axis(), false, angle, 0, 0, -1});
    t += T;
    cur = target;
  };
  Eigen::Matrix3d prev_cmd = Eigen::Matrix3d::Zero();
  Eigen::Vector3d dtheta = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < proc.steps.size(); ++i) {
    const ProcedureStep& st = proc.steps[i];
    // A step at the same commanded attitude as the one before (a rotation after
    // its static dwell, the -w run after the +w run) keeps the mounting: same error.
    Eigen::Vector3d draw(sd_place * place_rng.Gaussian(), sd_place * place_rng.Gaussian(),
                         sd_place * place_rng.Gaussian());
    if ((st.c_b_n - prev_cmd).norm() > 1e-9) dtheta = draw;
    prev_cmd = st.c_b_n;
    const Eigen::Matrix3d c_true = SmallRotation(dtheta) * st.c_b_n;
    tr.labels.push_back(st.label);
    tr.c_b_n_true.push_back(c_true);
    slew_to(c_true);
    if (st.kind == ProcedureStep::Kind::kStatic) {
      const double d = st.duration_s > 0 ? st.duration_s : opt.dwell_s;
      segs.push_back({Segment::Kind::kStatic, t, t + d, cur, Eigen::Vector3d::UnitZ(), false, 0, 0, 0,
                      static_cast<int>(i)});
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
                0, st.rate_radps, ramp, static_cast<int>(i)};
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

  // Noise per channel: gyro x, y, z, accel x, y, z.
  const double dt = 1.0 / opt.rate_hz;
  std::vector<ChannelNoise> noise;
  for (int ch = 0; ch < 6; ++ch) {
    const TriadModel& m = ch < 3 ? imu.truth.gyro : imu.truth.accel;
    const int i = ch % 3;
    noise.emplace_back(m.white_noise_density(i), m.bias_instability(i), m.random_walk(i), dt, rng.Split(ch));
  }
  Rng temp_rng = rng.Split(200);
  std::array<double, 6> carry{};
  std::array<double, 6> drift_sum{};  // stochastic bias over static dwells (counts)
  long drift_n = 0;
  const Eigen::Vector3d w_ie_n = site.EarthRateEnu();
  const Eigen::Vector3d f_n = site.SpecificForceEnu();
  const long n_samples = static_cast<long>(std::floor(t_end * opt.rate_hz));
  std::size_t si = 0;
  Eigen::Matrix3d c;
  Eigen::Vector3d w_table_b = Eigen::Vector3d::Zero();
  Eigen::Vector3d exact[2];                  // outputs without noise (counts)
  std::size_t exact_si = segs.size();        // static segment whose outputs `exact` holds
  for (long k = 0; k < n_samples; ++k) {
    const double tk = k * dt;
    while (si + 1 < segs.size() && tk >= segs[si].t1) ++si;
    if (segs[si].kind != Segment::Kind::kStatic || si != exact_si) {  // constant over a static dwell
      Evaluate(segs[si], tk, &c, &w_table_b);
      const Eigen::Vector3d w_b = c.transpose() * w_ie_n + w_table_b;
      const Eigen::Vector3d f_b = c.transpose() * f_n;
      exact[0] = imu.truth.gyro.Output(w_b, f_b);
      exact[1] = imu.truth.accel.Output(f_b, Eigen::Vector3d::Zero());
      exact_si = segs[si].kind == Segment::Kind::kStatic ? si : segs.size();
    }
    Eigen::Vector3d out[2] = {exact[0], exact[1]};
    const bool in_dwell = segs[si].kind == Segment::Kind::kStatic && tk >= segs[si].t0 && tk < segs[si].t1;
    drift_n += in_dwell;
    for (int ch = 0; ch < 6; ++ch) {
      const TriadModel& m = ch < 3 ? imu.truth.gyro : imu.truth.accel;
      const int i = ch % 3;
      const double e = m.scale_factor(i) * noise[ch].Next();
      if (in_dwell) drift_sum[ch] += m.scale_factor(i) * noise[ch].slow();
      double y = out[ch / 3](i) + e;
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
    const double temp = opt.temperature ? 25.0 + 2.0 * (1.0 - std::exp(-tk / 1800.0)) + 0.01 * temp_rng.Gaussian() : 0.0;
    sink(tk, out[0], out[1], temp);
  }
  tr.gyro_session_bias = imu.truth.gyro.bias;
  tr.accel_session_bias = imu.truth.accel.bias;
  if (drift_n > 0)
    for (int i = 0; i < 3; ++i) {
      tr.gyro_session_bias(i) += drift_sum[i] / drift_n;
      tr.accel_session_bias(i) += drift_sum[i + 3] / drift_n;
    }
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
  const std::string header = fmt::format("t,gx,gy,gz,ax,ay,az{}\n", options.temperature ? ",temp_c" : "");
  csv.Write(header);
  const bool qg = (imu.truth.gyro.quantization_counts.array() == 1.0).all();
  const bool qa = (imu.truth.accel.quantization_counts.array() == 1.0).all();
  constexpr std::size_t kLineRoom = 8 * 400;  // 8 numbers, each within AppendFixed's worst case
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
            p = (v == &g ? qg : qa) ? AppendInteger(p, static_cast<long long>((*v)(i))) : AppendFixed(p, (*v)(i), 4);
          }
        if (options.temperature) {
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

}  // namespace strapcal
