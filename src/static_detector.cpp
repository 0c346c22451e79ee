#include "strapcal/static_detector.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <array>
#include <bit>
#include <cstdint>
#include <deque>
#include <limits>

#include <nlohmann/json.hpp>

#include "strapcal/error.hpp"
#include "strapcal/norm_calibration.hpp"
#include "strapcal/procedure.hpp"
#include "strapcal/reader.hpp"
#include "strapcal/statistics.hpp"
#include "strapcal/rotation_integration.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

std::string StaticDetectorOptions::Validate() const {
  if (!(init_s >= 0)) return fmt::format("invalid option: init_s = {} (s); expected >= 0 (0: base level from the quietest part)", init_s);
  if (criterion_model != "m6" && criterion_model != "m9" && criterion_model != "stable")
    return fmt::format("invalid option: criterion_model = \"{}\"; expected m6, m9 or stable", criterion_model);
  if (window_samples < 11 || window_samples % 2 == 0)
    return fmt::format("invalid option: window_samples = {}; expected odd and >= 11", window_samples);
  if (multipliers.empty()) return "invalid option: multipliers is empty; expected at least one (e.g. 2..10)";
  for (double k : multipliers)
    if (!(k > 0) || !std::isfinite(k)) return fmt::format("invalid option: multiplier = {} (1); expected > 0", k);
  if (!(min_duration_s >= 0)) return fmt::format("invalid option: min_duration_s = {} (s); expected >= 0", min_duration_s);
  if (!(trim_s >= 0)) return fmt::format("invalid option: trim_s = {} (s); expected >= 0", trim_s);
  if (min_intervals < 2) return fmt::format("invalid option: min_intervals = {}; expected >= 2", min_intervals);
  if (!(reference > 0)) return fmt::format("invalid option: reference = {}; expected > 0", reference);
  return {};
}

std::string StaticDetection::BriefReport() const {
  return fmt::format("{} static intervals (multiplier {:g}, threshold {:.4g}, chi2/dof {:.3g}; base level {:.4g})",
                     intervals.size(), multiplier, threshold,
                     accel_fit.dof > 0 ? accel_fit.chi2 / accel_fit.dof : 0.0, init_variance);
}

namespace {

// The moving variance norm, one sample at a time: Push(x) of sample m gives
// s(m - h) once a whole window is in. The running sums and their re-sum every
// 4096 centres are those of the whole-array loop this replaced, so the same bits.
class MovingVariance {
 public:
  // The ring grows with the samples up to w + 1: a window longer than the
  // recording (the option is only bounded by the recording, which a stream
  // does not know in advance) holds no more than the samples read.
  explicit MovingVariance(int window) : w_(static_cast<std::size_t>(window)), h_(w_ / 2) {}
  std::size_t half() const { return h_; }
  bool Push(const Eigen::Vector3d& x, double* s) {
    const std::size_t m = m_++, R = w_ + 1, w = w_, h = h_;
    if (m == 0) o_ = x;  // origin against cancellation on large offsets (counts)
    if (m < R)
      ring_.push_back(x);
    else
      ring_[m % R] = x;
    if (m < w) {
      const Eigen::Vector3d d = x - o_;
      s1_ += d;
      s2_ += d.cwiseAbs2();
      if (m + 1 < w) return false;
    } else {
      const std::size_t i = m - h - 1;  // the previous centre
      const Eigen::Vector3d in = x - o_, out = ring_[(m - w) % R] - o_;
      s1_ += in - out;
      s2_ += in.cwiseAbs2() - out.cwiseAbs2();
      if ((i & 4095) == 0) {  // re-sum now and then: no drift of the running sums
        s1_.setZero();
        s2_.setZero();
        for (std::size_t k = i + 1 - h; k <= i + h + 1; ++k) {
          const Eigen::Vector3d d = ring_[k % R] - o_;
          s1_ += d;
          s2_ += d.cwiseAbs2();
        }
      }
    }
    const double wd = static_cast<double>(w);
    const Eigen::Vector3d var = ((s2_ - s1_.cwiseAbs2() / wd) / (wd - 1)).cwiseMax(0.0);
    *s = var.norm();
    return true;
  }

 private:
  std::size_t w_, h_, m_ = 0;
  std::vector<Eigen::Vector3d> ring_;  // the last w + 1 samples
  Eigen::Vector3d o_ = Eigen::Vector3d::Zero(), s1_ = Eigen::Vector3d::Zero(), s2_ = Eigen::Vector3d::Zero();
};

}  // namespace

std::vector<double> MovingVarianceNorm(std::span<const Eigen::Vector3d> x, int window_samples) {
  std::vector<double> s(x.size(), std::numeric_limits<double>::infinity());
  if (x.size() < static_cast<std::size_t>(window_samples)) return s;
  MovingVariance mv(window_samples);
  double v = 0;
  for (std::size_t m = 0; m < x.size(); ++m)
    if (mv.Push(x[m], &v)) s[m - mv.half()] = v;
  return s;
}

TriadModel EllipsoidPrior(Sensor sensor, const std::vector<PositionMean>& positions, double reference) {
  const int p = static_cast<int>(positions.size());
  if (p < 6)
    throw Error(fmt::format("{} ellipsoid start: {} positions; need at least 6 in different attitudes",
                            ToString(sensor), p));
  auto y = [&](int k) -> const Eigen::Vector3d& {
    return sensor == Sensor::kGyro ? positions[k].gyro : positions[k].accel;
  };
  Eigen::Vector3d m = Eigen::Vector3d::Zero();
  for (int k = 0; k < p; ++k) m += y(k);
  m /= p;
  Eigen::Vector3d sd = Eigen::Vector3d::Zero();
  for (int k = 0; k < p; ++k) sd += (y(k) - m).cwiseAbs2();
  sd = (sd / p).cwiseSqrt();
  // An axis whose means spread no more than their noise does not change between the poses.
  Eigen::Vector3d sem = Eigen::Vector3d::Zero();
  for (int k = 0; k < p; ++k) sem += sensor == Sensor::kGyro ? positions[k].gyro_sem : positions[k].accel_sem;
  sem /= p;
  for (int i = 0; i < 3; ++i)
    if (!(sd(i) > 10 * sem(i)) || !std::isfinite(sd(i)))
      throw Error(fmt::format("{} ellipsoid start: axis {} does not change between positions (spread {:.3g}, {:.3g} times "
                              "the noise of a mean); the poses must point every axis up and down",
                              ToString(sensor), "xyz"[i], sd(i), sem(i) > 0 ? sd(i) / sem(i) : 0.0));
  Eigen::MatrixXd A(p, 6);
  for (int k = 0; k < p; ++k) {
    const Eigen::Vector3d z = (y(k) - m).cwiseQuotient(sd);
    A.row(k) << z(0) * z(0), z(1) * z(1), z(2) * z(2), z(0), z(1), z(2);
  }
  const Eigen::VectorXd q = A.colPivHouseholderQr().solve(Eigen::VectorXd::Ones(p));
  TriadModel t;
  double s = 1;
  Eigen::Vector3d c;
  for (int i = 0; i < 3; ++i) {
    if (!(q(i) > 0))
      throw Error(fmt::format("{} ellipsoid start: the position means do not lie on an ellipsoid (axis {}); need "
                              "positions spread over all directions", ToString(sensor), "xyz"[i]));
    c(i) = -q(3 + i) / (2 * q(i));
    s += q(i) * c(i) * c(i);
  }
  for (int i = 0; i < 3; ++i) {
    t.bias(i) = m(i) + sd(i) * c(i);
    t.scale_factor(i) = sd(i) * std::sqrt(s / q(i)) / reference;
  }
  return t;
}

namespace {

// The first clause of a long message ("norm-lm: singular accel design (...): ...").
std::string ShortReason(const std::string& message) {
  std::string m = message;
  if (m.rfind("norm-lm: ", 0) == 0) m = m.substr(9);
  const std::size_t cut = std::min(m.find("): "), m.find("; "));
  if (cut != std::string::npos) m = m.substr(0, cut + (m.compare(cut, 3, "): ") == 0 ? 1 : 0));
  if (m.size() > 120) m = m.substr(0, 117) + "...";
  return m;
}

// A pass over every sample of the source (Rewind first).
template <typename F>
void ForEachSample(SampleSource& src, F&& f) {
  src.Rewind();
  SampleBlock b;
  std::size_t m = 0;
  while (src.Next(&b))
    for (std::size_t k = 0; k < b.n; ++k, ++m) f(m, b.t[k], b.gyro[k], b.accel[k]);
}

// The value of rank rank_of(count) (0-based, ascending) among the `count`
// finite moving-variance values of the source, without holding them: each
// pass narrows the value's bit pattern by 16 bits (non-negative doubles sort
// as their bits) until the values left under that prefix fit in memory, then
// selects among those. The same value as nth_element on all of them; NaN when
// there are none.
double SelectMovingVariance(SampleSource& src, int window, std::size_t (*rank_of)(std::size_t)) {
  constexpr std::size_t kCollect = std::size_t{1} << 20;  // values held at most (8 MB)
  std::uint64_t prefix = 0;
  int known = 0;  // bits of the prefix
  std::size_t rank = 0, under = 0;
  bool first = true;
  auto matches = [&](std::uint64_t bits) { return known == 0 || (bits >> (64 - known)) == prefix; };
  auto each = [&](auto&& f) {
    MovingVariance mv(window);
    double v = 0;
    ForEachSample(src, [&](std::size_t, double, const Eigen::Vector3d&, const Eigen::Vector3d& a) {
      if (mv.Push(a, &v) && std::isfinite(v)) f(std::bit_cast<std::uint64_t>(v));
    });
  };
  while (first || (under > kCollect && known < 64)) {
    std::vector<std::size_t> hist(std::size_t{1} << 16, 0);
    std::size_t count = 0;
    each([&](std::uint64_t bits) {
      if (!matches(bits)) return;
      ++count;
      ++hist[(bits >> (48 - known)) & 0xffff];
    });
    if (first) {
      if (count == 0) return std::numeric_limits<double>::quiet_NaN();
      rank = rank_of(count);
      first = false;
    }
    std::size_t bucket = 0;
    while (rank >= hist[bucket]) rank -= hist[bucket++];
    prefix = (prefix << 16) | bucket;
    known += 16;
    under = hist[bucket];
  }
  std::vector<double> left;
  left.reserve(under);
  each([&](std::uint64_t bits) {
    if (matches(bits)) left.push_back(std::bit_cast<double>(bits));
  });
  std::nth_element(left.begin(), left.begin() + static_cast<long>(rank), left.end());
  return left[rank];
}

// A candidate interval of one multiplier: its window [a, b) and the two-pass
// statistics of its six channels (gyro x y z, accel x y z), as AverageWindow.
struct Window {
  std::size_t a = 0, b = 0;
  double t_a = 0, t_last = 0;  // t[a], t[b - 1] (s)
  BatchMeansTwoPass<6> m;
  static BatchMeansTwoPass<6>::Lanes Join(const Eigen::Vector3d& g, const Eigen::Vector3d& x) {
    BatchMeansTwoPass<6>::Lanes v;
    v << g(0), g(1), g(2), x(0), x(1), x(2);
    return v;
  }
  StaticInterval Interval() const {
    StaticInterval iv;
    iv.i0 = a;
    iv.i1 = b;
    PositionMean& p = iv.mean;
    p.start_s = t_a;
    p.end_s = t_last;
    p.n_samples = b - a;
    for (int i = 0; i < 3; ++i) {
      const SeriesStats g = m.Result(i), x = m.Result(3 + i);
      p.gyro(i) = g.mean, p.gyro_sd(i) = g.sd, p.gyro_sem(i) = g.sem;
      p.accel(i) = x.mean, p.accel_sd(i) = x.sd, p.accel_sem(i) = x.sem;
    }
    return iv;
  }
};

// The runs of window centres below one threshold, as they stream past. A run
// of static centres [i, j) gives the interval [a, b): a the first sample at
// or after t[i] + trim, b the first after t[j - 1] - trim (not before a); kept
// when b > a + 1 and it lasts min_duration_s. A sample is added to the
// interval's sums once a static centre trim_s later proves it inside, so no
// sample is held longer than trim_s plus a window.
struct Runs {
  double multiplier = 0, threshold = 0;
  bool in = false, have_a = false;
  std::size_t scan = 0, next = 0;  // the search for a; the next sample to add
  double t_i = 0;
  Window cur;
  std::vector<Window> found;
};

struct Kept {
  double t;
  Eigen::Vector3d g, a;
  BatchMeansTwoPass<6>::Lanes v;  // g and a side by side
};

// What the first pass saw.
struct Scan {
  std::size_t n = 0, i_init = 0, finite = 0, quiet_below = 0;
  bool have_i_init = false, have_base = false;
  double t0 = 0, t_last = 0, base = std::numeric_limits<double>::quiet_NaN();
  std::vector<double> early;   // s of centres h, h + 1, ... until the base is known
  std::vector<double> init_t;  // t of the samples [0, i_init)
  std::vector<Runs> runs;      // one per multiplier
};

// The base level only means something when the initial period is at rest.
// Motion in it shows as moving-variance values far above the median of that
// period; an initial period that moves throughout, as a base level far above
// the quietest parts of the recording (the 5 % quantile of the moving
// variance: counted in the scan, its value found only for the message).
void CheckInitialRest(SampleSource& src, const Scan& sc, const StaticDetectorOptions& o) {
  const std::size_t h = static_cast<std::size_t>(o.window_samples / 2), i_init = sc.i_init;
  const double base = sc.base;
  if (i_init <= 2 * h + 1) return;
  std::vector<double> init(sc.early.begin(), sc.early.begin() + static_cast<long>(i_init - 2 * h));
  std::vector<double> sorted = init;
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<long>(sorted.size() / 2), sorted.end());
  const double median = sorted[sorted.size() / 2];
  const double factor = std::max(3.0, *std::max_element(o.multipliers.begin(), o.multipliers.end()));
  const double t0 = sc.t0;
  for (std::size_t k = 0; k < init.size(); ++k) {
    if (!(init[k] > factor * median)) continue;
    const std::size_t at = std::min(k + 2 * h, sc.n - 1);  // window centre k + h sees motion from sample k + 2h
    const double t_move = sc.init_t[at] - t0;
    // The motion has begun by t_move, within a window's length before it.
    const double window_s = o.window_samples * (sc.t_last - t0) / static_cast<double>(sc.n - 1);
    const double still = std::floor(t_move - window_s);
    const double min_init = 2.0 * window_s;
    throw Error(fmt::format(
        "the initial rest period (the first {:g} s, option --init) is not at rest: the accelerometers move by {:.3g} s "
        "(moving variance {:.3g} times the median of that period); {}",
        o.init_s, t_move, init[k] / median,
        still >= min_init ? fmt::format("give --init {:g} (the still part), or record a longer rest at the start", still)
                          : fmt::format("start the recording with a rest of at least {:g} s", o.init_s)));
  }
  // base > 2·factor·v holds for the smallest values only: the quantile is below that
  // bound exactly when more values than its rank are.
  if (sc.quiet_below <= sc.finite / 20) return;
  const double quiet = SelectMovingVariance(src, o.window_samples, [](std::size_t n) { return n / 20; });
  if (base > 2 * factor * quiet)
    throw Error(fmt::format(
        "the initial rest period (the first {:g} s, option --init) is not at rest: its accelerometer variance is "
        "{:.3g} times that of the quietest parts of the recording; start the recording with a rest of at least {:g} s, "
        "or give --init S for the rest it starts with",
        o.init_s, base / quiet, o.init_s));
}

// The first pass: moving variance, base level from the initial period (or
// `base` given), the runs of every multiplier with their first sums.
Scan ScanSource(SampleSource& src, const StaticDetectorOptions& o, double base) {
  Scan sc;
  const std::size_t w = static_cast<std::size_t>(o.window_samples), h = w / 2;
  const double factor = std::max(3.0, *std::max_element(o.multipliers.begin(), o.multipliers.end()));
  const bool from_init = o.init_s > 0;
  if (!from_init) sc.base = base, sc.have_base = std::isfinite(base) && base > 0;
  bool stopped = !from_init && !sc.have_base;  // the base is unusable: the checks at the end say why
  for (double k : o.multipliers) {
    Runs r;
    r.multiplier = k;
    r.threshold = k * sc.base;
    sc.runs.push_back(std::move(r));
  }
  std::deque<Kept> kept;
  std::size_t kept0 = 0;  // index of kept.front()
  auto at = [&](std::size_t i) -> const Kept& { return kept[i - kept0]; };
  auto end_run = [&](Runs& r) {
    if (r.have_a) {
      r.cur.b = r.next;
      if (r.cur.b > r.cur.a + 1 && r.cur.t_last - r.cur.t_a >= o.min_duration_s) r.found.push_back(std::move(r.cur));
    }
    r.in = r.have_a = false;
    r.cur = Window{};
  };
  auto centre = [&](std::size_t c, double v) {
    if (std::isfinite(v)) ++sc.finite;
    if (sc.base > 2 * factor * v) ++sc.quiet_below;
    const double tc = at(c).t;
    for (Runs& r : sc.runs) {
      if (!(v < r.threshold)) {
        if (r.in) end_run(r);
        continue;
      }
      if (!r.in) r.in = true, r.scan = c, r.t_i = tc;
      if (!r.have_a) {
        const double target = r.t_i + o.trim_s;
        while (r.scan <= c && at(r.scan).t < target) ++r.scan;
        if (r.scan > c) continue;
        r.have_a = true;
        r.cur.a = r.next = r.scan;
        r.cur.t_a = at(r.scan).t;
      }
      const double last = tc - o.trim_s;
      for (; r.next <= c && !(at(r.next).t > last); ++r.next) {
        const Kept& x = at(r.next);
        r.cur.m.Add1(x.v);
        r.cur.t_last = x.t;
      }
    }
  };
  MovingVariance mv(o.window_samples);
  ForEachSample(src, [&](std::size_t m, double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a) {
    if (m == 0) sc.t0 = t;
    sc.t_last = t;
    sc.n = m + 1;
    kept.push_back({t, g, a, Window::Join(g, a)});
    double v = 0;
    const bool have_v = mv.Push(a, &v);
    if (stopped) {
      kept.clear();
      kept0 = m + 1;
      return;
    }
    if (have_v) {
      if (sc.have_base) centre(m - h, v);
      else sc.early.push_back(v);
    }
    if (from_init && !sc.have_i_init && t >= sc.t0 + o.init_s) {
      // The initial period [0, i_init) is in: its base level, then the centres seen so far.
      sc.have_i_init = true;
      sc.i_init = m;
      for (std::size_t i = 0; i < m; ++i) sc.init_t.push_back(at(i).t);
      if (m >= w) {
        Recording r0;
        for (std::size_t i = 0; i < m; ++i) {
          r0.t.push_back(at(i).t);
          r0.gyro.push_back(at(i).g);
          r0.accel.push_back(at(i).a);
        }
        sc.base = AverageWindow(r0, 0, m).accel_sd.cwiseAbs2().norm();
      }
      sc.have_base = std::isfinite(sc.base) && sc.base > 0;
      if (!sc.have_base) {
        stopped = true;
        return;
      }
      for (Runs& r : sc.runs) r.threshold = r.multiplier * sc.base;
      for (std::size_t k = 0; k < sc.early.size(); ++k) centre(h + k, sc.early[k]);
    }
    if (!sc.have_base) return;
    // Keep only what a run may still add, and the window.
    std::size_t need = m + 1 > h ? m + 1 - h : 0;  // the next centre
    for (const Runs& r : sc.runs)
      if (r.in) need = std::min(need, r.have_a ? r.next : r.scan);
    while (kept0 < need) kept.pop_front(), ++kept0;
  });
  if (sc.have_base && !stopped)
    for (Runs& r : sc.runs)
      if (r.in) end_run(r);  // the last centres (closer than h to the end) are not static
  return sc;
}

// The second pass: the squared deviations and batch sums of every window.
void AverageWindows(SampleSource& src, Scan* sc) {
  std::vector<std::size_t> q(sc->runs.size(), 0);
  for (Runs& r : sc->runs)
    for (Window& x : r.found) x.m.EndFirstPass();
  ForEachSample(src, [&](std::size_t k, double, const Eigen::Vector3d& g, const Eigen::Vector3d& a) {
    const BatchMeansTwoPass<6>::Lanes v = Window::Join(g, a);
    for (std::size_t i = 0; i < sc->runs.size(); ++i) {
      std::vector<Window>& f = sc->runs[i].found;
      while (q[i] < f.size() && k >= f[q[i]].b) ++q[i];
      if (q[i] < f.size() && k >= f[q[i]].a) f[q[i]].m.Add2(v);
    }
  });
}

nlohmann::ordered_json Vec(const Eigen::Vector3d& v) { return nlohmann::ordered_json::array({v(0), v(1), v(2)}); }

}  // namespace

std::vector<StaticInterval> WidenToStillSpan(const Recording& rec, const std::vector<StaticInterval>& intervals,
                                             const StaticDetectorOptions& o, double session_trim_s) {
  std::vector<StaticInterval> out;
  const std::size_t h = static_cast<std::size_t>(o.window_samples / 2), n = rec.size();
  for (std::size_t k = 0; k < intervals.size(); ++k) {
    const StaticInterval& iv = intervals[k];
    // The still span: the detected interval, its edge trim, and half a window.
    std::size_t a = rec.LowerIndex(rec.t[iv.i0] - o.trim_s);
    std::size_t b = std::min(n, rec.LowerIndex(rec.t[iv.i1 - 1] + o.trim_s) + 1);
    a = a > h ? a - h : 0;
    b = std::min(n, b + h);
    if (k > 0) a = std::max(a, intervals[k - 1].i1);
    if (k + 1 < intervals.size()) b = std::min(b, intervals[k + 1].i0);
    // Less the session's trim.
    const std::size_t a2 = rec.LowerIndex(rec.t[a] + session_trim_s);
    std::size_t b2 = b;
    while (b2 > a2 && rec.t[b2 - 1] > rec.t[b - 1] - session_trim_s) --b2;
    StaticInterval w = iv;
    if (b2 > a2 + 1) w.i0 = a2, w.i1 = b2;
    w.mean = AverageWindow(rec, w.i0, w.i1);
    w.mean.label = iv.mean.label;
    out.push_back(w);
  }
  return out;
}

StaticDetection DetectStatic(const Recording& rec, const StaticDetectorOptions& o) {
  RecordingSource src(rec);
  return DetectStatic(src, o);
}

StaticDetection DetectStatic(SampleSource& src, const StaticDetectorOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  // Base level: variance norm over the initial rest period (in the scan), or
  // the 10th percentile of the moving variance (passes of its own).
  const double quantile_base =
      o.init_s > 0 ? 0.0 : SelectMovingVariance(src, o.window_samples, [](std::size_t n) { return n / 10; });
  Scan sc = ScanSource(src, o, quantile_base);
  const std::size_t n = sc.n;
  if (n < static_cast<std::size_t>(o.window_samples) || sc.t_last - sc.t0 <= o.init_s)
    throw Error(fmt::format("recording too short: {} samples over {:.3g} s; need more than the initial rest period "
                            "of {} s (option init) and a window of {} samples",
                            n, n ? sc.t_last - sc.t0 : 0.0, o.init_s, o.window_samples));
  const std::size_t i_init = sc.i_init;
  if (o.init_s > 0 && i_init < static_cast<std::size_t>(o.window_samples))
    throw Error(fmt::format("the initial rest period of {} s holds {} samples; need at least the window ({})", o.init_s,
                            i_init, o.window_samples));
  StaticDetection d;
  d.init_variance = sc.base;
  if (!std::isfinite(d.init_variance))
    throw Error("the accelerometer variance over the initial rest period is not finite (NaN or Inf in the data)");
  if (!(d.init_variance > 0))
    throw Error(fmt::format("the accelerometer outputs do not vary at all over the initial {} s; a variance threshold "
                            "cannot be set (quantized or synthetic data without noise?)", o.init_s));
  if (o.init_s > 0) CheckInitialRest(src, sc, o);
  AverageWindows(src, &sc);
  // The intervals of each multiplier, labelled in time order.
  std::vector<std::vector<StaticInterval>> sets;
  for (const Runs& r : sc.runs) {
    std::vector<StaticInterval> set;
    for (std::size_t k = 0; k < r.found.size(); ++k) {
      set.push_back(r.found[k].Interval());
      set.back().mean.label = fmt::format("s{:02d}", k + 1);
    }
    sets.push_back(std::move(set));
  }

  if (o.criterion_model == "stable") {
    // No fit: the middle of the longest run of multipliers that give the same
    // number of intervals (at least min_intervals): rests that do not depend on the threshold.
    std::size_t best0 = 0, best_len = 0;
    for (std::size_t i = 0; i < sets.size();) {
      std::size_t j = i;
      while (j + 1 < sets.size() && sets[j + 1].size() == sets[i].size()) ++j;
      if (sets[i].size() >= o.min_intervals && j - i + 1 > best_len) best0 = i, best_len = j - i + 1;
      i = j + 1;
    }
    for (std::size_t i = 0; i < sets.size(); ++i) {
      ThresholdCandidate c;
      c.multiplier = o.multipliers[i];
      c.threshold = c.multiplier * d.init_variance;
      c.intervals = sets[i].size();
      c.usable = sets[i].size() >= o.min_intervals;
      c.chi2_per_dof = std::numeric_limits<double>::quiet_NaN();
      if (!c.usable) c.note = fmt::format("fewer than {} (--min-intervals)", o.min_intervals);
      d.candidates.push_back(c);
    }
    if (best_len == 0)
      throw Error(fmt::format("static detection failed: no threshold gives {} rests (--min-intervals); the most was {}",
                              o.min_intervals, [&] { std::size_t m = 0; for (auto& x : sets) m = std::max(m, x.size()); return m; }()));
    const std::size_t pick = best0 + (best_len - 1) / 2;
    d.multiplier = o.multipliers[pick];
    d.threshold = d.multiplier * d.init_variance;
    d.intervals = std::move(sets[pick]);
    return d;
  }
  double best = std::numeric_limits<double>::infinity();
  std::size_t most = 0, fitted = 0;
  std::string first_refusal;  // the full message of the first refused fit, for its advice
  for (std::size_t ki = 0; ki < o.multipliers.size(); ++ki) {
    const double k = o.multipliers[ki];
    ThresholdCandidate c;
    c.multiplier = k;
    c.threshold = k * d.init_variance;
    c.chi2_per_dof = std::numeric_limits<double>::infinity();
    std::vector<StaticInterval> iv = std::move(sets[ki]);
    c.intervals = iv.size();
    most = std::max(most, iv.size());
    if (iv.size() < o.min_intervals) {
      c.note = fmt::format("fewer than {} (--min-intervals)", o.min_intervals);
      d.candidates.push_back(c);
      continue;
    }
    ++fitted;
    std::vector<PositionMean> means;
    for (const auto& x : iv) means.push_back(x.mean);
    try {
      NormOptions no;
      no.model = o.criterion_model == "m6" ? NormModel::kM6 : NormModel::kM9;
      const TriadModel prior = EllipsoidPrior(Sensor::kAccel, means, o.reference);
      TriadCalibration fit = NormLM(Sensor::kAccel, means, o.reference, prior, no);
      if (!fit.converged()) {
        c.note = ShortReason(fit.message);
        if (first_refusal.empty()) first_refusal = fit.message;
      } else {
        c.chi2_per_dof = fit.dof > 0 ? fit.chi2 / fit.dof : std::numeric_limits<double>::infinity();
        c.usable = std::isfinite(c.chi2_per_dof);
        if (!c.usable) c.note = "no degrees of freedom left";
      }
      if (c.usable && c.chi2_per_dof < best) {
        best = c.chi2_per_dof;
        d.multiplier = k;
        d.threshold = c.threshold;
        d.intervals = std::move(iv);
        d.accel_fit = std::move(fit);
      }
    } catch (const Error& e) {
      c.note = ShortReason(e.what());
      if (first_refusal.empty()) first_refusal = e.what();
    }
    d.candidates.push_back(c);
  }
  if (!std::isfinite(best)) {
    // One line per run of thresholds that gave the same, and advice for what was found.
    std::string lines;
    for (std::size_t i = 0; i < d.candidates.size();) {
      std::size_t j = i;
      while (j + 1 < d.candidates.size() && d.candidates[j + 1].intervals == d.candidates[i].intervals &&
             d.candidates[j + 1].note == d.candidates[i].note)
        ++j;
      const auto& c = d.candidates[i];
      lines += fmt::format("\n  k = {:g}{}: {} interval{}, {}",
                           c.multiplier, j > i ? fmt::format(" to {:g}", d.candidates[j].multiplier) : "",
                           c.intervals, c.intervals == 1 ? "" : "s", c.note);
      i = j + 1;
    }
    // The fit's own advice ("Add positions ..."), which says what the found poses lack.
    std::string fit_advice;
    if (const std::size_t a = first_refusal.find("Add positions"); a != std::string::npos)
      fit_advice = first_refusal.substr(a, first_refusal.find('.', a) + 1 - a);
    else if (first_refusal.size() <= 200)
      fit_advice = first_refusal;
    const std::string advice =
        fitted == 0
            ? fmt::format("found at most {} static intervals, fewer than the {} needed (--min-intervals): record more "
                          "poses with rests of a few seconds (every axis up and down), or check that the rests are "
                          "as quiet as the initial {} s", most, o.min_intervals, o.init_s)
            : fmt::format("the intervals found do not support the m9 norm fit that chooses the threshold{}",
                          fit_advice.empty() ? " (reasons below)" : ": " + fit_advice);
    throw Error(fmt::format("static detection failed: {}; per threshold k (times the initial variance):{}", advice,
                            lines));
  }
  return d;
}

std::string ToJson(const StaticDetection& d, const std::string& source, ValueUnit gyro_unit, ValueUnit accel_unit) {
  nlohmann::ordered_json j;
  j["format"] = "strapcal-intervals";
  j["version"] = 1;
  j["source"] = source;
  j["units"] = {{"time", "s"}, {"gyro", ToString(gyro_unit)}, {"accel", ToString(accel_unit)}};
  j["base_variance"] = d.init_variance;
  j["multiplier"] = d.multiplier;
  j["threshold"] = d.threshold;
  j["criterion"] = "chi2/dof of the m9 norm fit of the interval means (lowest kept)";
  nlohmann::ordered_json cand = nlohmann::ordered_json::array();
  for (const auto& c : d.candidates) {
    nlohmann::ordered_json x;
    x["multiplier"] = c.multiplier;
    x["threshold"] = c.threshold;
    x["intervals"] = c.intervals;
    if (c.usable) x["chi2_per_dof"] = c.chi2_per_dof;
    else x["refused"] = c.note;
    cand.push_back(x);
  }
  j["candidates"] = cand;
  nlohmann::ordered_json iv = nlohmann::ordered_json::array();
  for (const auto& s : d.intervals) {
    nlohmann::ordered_json x;
    x["label"] = s.mean.label;
    x["start_s"] = s.mean.start_s;
    x["end_s"] = s.mean.end_s;
    x["duration_s"] = s.duration_s();
    x["first_sample"] = s.i0;
    x["samples"] = s.i1 - s.i0;
    x["accel_mean"] = Vec(s.mean.accel);
    x["accel_noise_sd"] = Vec(s.mean.accel_sd);
    x["accel_mean_sem"] = Vec(s.mean.accel_sem);
    x["gyro_mean"] = Vec(s.mean.gyro);
    x["gyro_noise_sd"] = Vec(s.mean.gyro_sd);
    x["gyro_mean_sem"] = Vec(s.mean.gyro_sem);
    iv.push_back(x);
  }
  j["intervals"] = iv;
  return j.dump(2) + "\n";
}

Session SessionTemplate(const Recording& rec, const StaticDetection& d, const SessionTemplateOptions& o) {
  RecordingSource src(rec);
  return SessionTemplate(src, d, o);
}

Session SessionTemplate(SampleSource& src, const StaticDetection& d, const SessionTemplateOptions& o) {
  // One pass: the rate, and the samples of each motion [a.i1 - 1, b.i0] between consecutive rests.
  std::size_t n = 0;
  double t0 = 0, t_last = 0;
  std::vector<Recording> motions(d.intervals.size() > 1 ? d.intervals.size() - 1 : 0);
  std::size_t q = 0;
  ForEachSample(src, [&](std::size_t m, double t, const Eigen::Vector3d& g, const Eigen::Vector3d& a) {
    if (m == 0) t0 = t;
    t_last = t;
    n = m + 1;
    while (q < motions.size() && m > d.intervals[q + 1].i0) ++q;
    if (q < motions.size() && m + 1 >= d.intervals[q].i1) {
      motions[q].t.push_back(t);
      motions[q].gyro.push_back(g);
      motions[q].accel.push_back(a);
    }
  });
  Session s;
  s.recording = o.recording.empty() ? std::vector<std::string>{"recording.csv"} : o.recording;
  s.gyro_unit = o.gyro_unit;
  s.accel_unit = o.accel_unit;
  if (n > 1) s.sample_rate_hz = static_cast<double>(n - 1) / (t_last - t0);
  s.procedure = "detected";
  if (o.gyro_prior && o.accel_prior) s.nominal = ImuModel{"", *o.gyro_prior, *o.accel_prior};
  // Specific force in the body frame: physical units as read; counts through the prior, else
  // through the detection's own norm fit (its scale factors are positive: signs assumed).
  const bool accel_si = o.accel_unit != ValueUnit::kCounts;
  auto force = [&](const Eigen::Vector3d& y) -> Eigen::Vector3d {
    if (accel_si) return y;
    if (o.accel_prior) return o.accel_prior->Input(y);
    return CalibratedInput(d.accel_fit, y);
  };
  s.notes.push_back("Template written by strapcal detect from the detected rests; check it before use. Windows are in "
                    "seconds of the recording as read.");
  s.notes.push_back("suggested_orientation puts the measured up axis up; its heading (the other two letters) is a "
                    "guess: the rests do not show it. Rename it to \"orientation\" only where you know the attitude "
                    "(known-attitude methods need it; norm methods do not).");
  if (!accel_si && !o.accel_prior)
    s.notes.push_back("The accelerometers are in counts and no prior was given: up_axis assumes positive scale factors "
                      "(a negative one mirrors that axis).");
  const double cos_tol = std::cos(o.axis_tolerance_deg * units::kDeg);
  for (const StaticInterval& iv : d.intervals) {
    SessionPosition p;
    p.label = iv.mean.label;
    p.start_s = iv.mean.start_s;
    p.end_s = iv.mean.end_s;
    p.accel_mean = iv.mean.accel;
    const Eigen::Vector3d f = force(iv.mean.accel);
    p.specific_force_mps2 = f;
    Eigen::Index axis = 0;
    f.cwiseAbs().maxCoeff(&axis);
    if (f.norm() > 0 && std::abs(f(axis)) / f.norm() >= cos_tol) {
      const bool up = f(axis) > 0;  // at rest the specific force points up
      p.up_axis = fmt::format("{}{}", up ? "+" : "-", "xyz"[axis]);
      p.suggested_orientation = AxisUpLetters(static_cast<int>(axis), up);
    }
    s.positions.push_back(p);
  }
  // Motions: integrate the gyros between consecutive rests, with the bias
  // interpolated between the two rests' gyro means.
  std::optional<Eigen::Matrix3d> M;
  if (o.gyro_unit != ValueUnit::kCounts) M = Eigen::Matrix3d::Identity();
  else if (o.gyro_prior)
    M = (Eigen::Matrix3d::Identity() + o.gyro_prior->misalignment).inverse() *
        o.gyro_prior->scale_factor.cwiseInverse().asDiagonal();
  if (!M) {
    s.notes.push_back("No rotations: the gyros are in counts and no prior was given to scale them (give --gyro-unit or "
                      "--prior to detect).");
    return s;
  }
  for (std::size_t k = 0; k + 1 < d.intervals.size(); ++k) {
    const StaticInterval &a = d.intervals[k], &b = d.intervals[k + 1];
    const Recording& mo = motions[k];  // samples a.i1 - 1 .. b.i0
    const Eigen::Matrix3d R = IntegrateRotation(mo, 0, mo.size() - 1, *M, a.mean.gyro, b.mean.gyro);
    const Eigen::AngleAxisd aa(R);
    SessionRotation r;
    r.label = a.mean.label + "-" + b.mean.label;
    r.frame = "body";
    r.axis = aa.angle() > 0 ? aa.axis() : Eigen::Vector3d::UnitZ();
    r.angle_rad = aa.angle();
    r.start_s = mo.t.front();
    r.end_s = mo.t.back();
    s.rotations.push_back(r);
  }
  return s;
}

}  // namespace strapcal
