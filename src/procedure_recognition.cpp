#include "strapcal/procedure_recognition.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"
#include "enum_words.hpp"

namespace strapcal {
namespace {

constexpr RecordedProcedure kProcedures[] = {RecordedProcedure::kAuto, RecordedProcedure::kFerraris,
                                             RecordedProcedure::kMultiPose, RecordedProcedure::kSixRest};

std::string FaceName(int axis, bool up) { return fmt::format("{}{} up", up ? "+" : "-", "xyz"[axis]); }

// Nearest body axis of a unit vector: its index and the angle to it (deg).
int NearestAxis(const Eigen::Vector3d& u, double* off_deg) {
  int k = 0;
  u.cwiseAbs().maxCoeff(&k);
  *off_deg = std::acos(std::clamp(std::abs(u(k)), 0.0, 1.0)) / units::kDeg;
  return k;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

}  // namespace

const char* ToString(RecordedProcedure p) {
  switch (p) {
    case RecordedProcedure::kAuto: return "auto";
    case RecordedProcedure::kFerraris: return "ferraris";
    case RecordedProcedure::kMultiPose: return "multi-pose";
    case RecordedProcedure::kSixRest: return "six-rest";
  }
  return "?";
}

RecordedProcedure ParseRecordedProcedure(const std::string& s) {
  return enum_words::Parse(s, kProcedures, "procedure");
}

std::string ProcedureRecognitionOptions::Validate() const {
  if (!(axis_tolerance_deg > 0 && axis_tolerance_deg < 45))
    return fmt::format("invalid option: axis_tolerance_deg = {} (deg); expected 0 to 45", axis_tolerance_deg);
  if (!(turn_axis_tolerance_deg > 0 && turn_axis_tolerance_deg < 45))
    return fmt::format("invalid option: turn_axis_tolerance_deg = {} (deg); expected 0 to 45", turn_axis_tolerance_deg);
  if (!(whole_turn_tolerance_deg > 0 && whole_turn_tolerance_deg < 180))
    return fmt::format("invalid option: whole_turn_tolerance_deg = {} (deg); expected 0 to 180", whole_turn_tolerance_deg);
  if (!(min_straightness > 0 && min_straightness <= 1))
    return fmt::format("invalid option: min_straightness = {} (1); expected 0 to 1", min_straightness);
  if (!(long_rest_s > 0)) return fmt::format("invalid option: long_rest_s = {} (s); expected > 0", long_rest_s);
  return {};
}

std::string ProcedureRecognition::BriefReport() const {
  return fmt::format("procedure {}: {} rests ({} on a face, {} of the 6 faces), {} motions ({} whole turns); {}",
                     procedure == RecordedProcedure::kAuto ? "not recognised" : ToString(procedure), faces.size(),
                     aligned_rests, distinct_faces, motions.size(), whole_turns, reason);
}

namespace {
// z with P(|N(0,1)| > z) = p, by bisection.
double TwoSidedNormalBound(double p) {
  double lo = 0, hi = 40;
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (std::erfc(mid / std::sqrt(2.0)) > p ? lo : hi) = mid;
  }
  return hi;
}
}  // namespace

std::vector<StaticInterval> TrimToGyroRest(const Recording& rec, const std::vector<StaticInterval>& rests, int smooth,
                                           double k_sigma, std::size_t min_samples) {
  std::vector<StaticInterval> out;
  for (const auto& iv : rests) {
    const std::size_t n = iv.i1 - iv.i0;
    if (n < static_cast<std::size_t>(2 * smooth + 1)) continue;
    Eigen::Vector3d med, mad;
    std::vector<double> v(n);
    for (int a = 0; a < 3; ++a) {
      // The output's quantum, in the recording's unit (1 for counts; rad/s after a unit
      // conversion): the smallest step between samples. The spread is at least half of it, so
      // that a quantized output whose MAD is 0 is not flagged at every step.
      double quantum = std::numeric_limits<double>::infinity();
      for (std::size_t j = 0; j < n; ++j) {
        v[j] = rec.gyro[iv.i0 + j](a);
        if (j > 0 && v[j] != v[j - 1]) quantum = std::min(quantum, std::abs(v[j] - v[j - 1]));
      }
      med(a) = Median(v);
      for (std::size_t j = 0; j < n; ++j) v[j] = std::abs(v[j] - med(a));
      mad(a) = std::max(1.4826 * Median(v), std::isfinite(quantum) ? 0.5 * quantum : 0.0);
    }
    // k_sigma, raised so that noise alone crosses it in the whole rest with probability 1e-3
    // (Bonferroni over the 3n moving means, a bound for overlapping ones): on a 120 s FOG rest
    // a fixed 4 sigma was crossed by chance in about one rest of three, and the longest quiet
    // run then cut a still rest in two (six-rest means from half their samples).
    const double tests = 3.0 * static_cast<double>(n);
    const double k = std::max(k_sigma, TwoSidedNormalBound(1e-3 / tests));
    const Eigen::Vector3d limit = k * mad / std::sqrt(static_cast<double>(smooth));
    // Quiet flags of the moving mean centred on each sample.
    const std::size_t h = static_cast<std::size_t>(smooth / 2);
    std::vector<char> quiet(n, 0);
    Eigen::Vector3d acc = Eigen::Vector3d::Zero();
    for (std::size_t j = 0; j < static_cast<std::size_t>(smooth); ++j) acc += rec.gyro[iv.i0 + j];
    for (std::size_t c = h; c + h < n; ++c) {
      if (c > h) acc += rec.gyro[iv.i0 + c + h] - rec.gyro[iv.i0 + c - h - 1];
      quiet[c] = ((acc / smooth - med).cwiseAbs().array() <= limit.array()).all();
    }
    std::size_t best0 = 0, best1 = 0;
    for (std::size_t j = 0; j < n;) {
      if (!quiet[j]) { ++j; continue; }
      std::size_t k = j;
      while (k < n && quiet[k]) ++k;
      if (k - j > best1 - best0) best0 = j, best1 = k;
      j = k;
    }
    if (best1 - best0 < min_samples) continue;
    StaticInterval t;
    t.i0 = iv.i0 + best0;
    t.i1 = iv.i0 + best1;
    t.mean = AverageWindow(rec, t.i0, t.i1);
    t.mean.label = iv.mean.label;
    out.push_back(t);
  }
  return out;
}

ProcedureRecognition RecognizeProcedure(const Recording& rec, const std::vector<StaticInterval>& iv,
                                        const ProcedureRecognitionOptions& o) {
  if (const std::string e = o.Validate(); !e.empty()) throw UsageError(e);
  if (iv.size() < 2)
    throw Error(fmt::format("{} rest{} found; a calibration procedure needs at least 6 rests", iv.size(),
                            iv.size() == 1 ? "" : "s"));
  ProcedureRecognition r;
  std::vector<Eigen::Vector3d> up(iv.size());
  bool seen[3][2] = {};
  for (std::size_t k = 0; k < iv.size(); ++k) {
    Eigen::Vector3d f = iv[k].mean.accel;
    if (o.accel_prior) f = (f - o.accel_prior->bias).cwiseQuotient(o.accel_prior->scale_factor);
    up[k] = f.normalized();
    RestFace face;
    face.label = iv[k].mean.label;
    face.duration_s = iv[k].duration_s();
    double off = 0;
    const int a = NearestAxis(up[k], &off);
    face.off_axis_deg = off;
    if (off <= o.axis_tolerance_deg) {
      face.axis = a;
      face.up = up[k](a) > 0;
      seen[a][face.up ? 0 : 1] = true;
      ++r.aligned_rests;
    }
    r.faces.push_back(face);
  }
  for (auto& s : seen) r.distinct_faces += s[0] + s[1];

  const Eigen::Matrix3d M = o.gyro_scale.value_or(Eigen::Matrix3d::Identity());
  std::vector<double> changing;   // |integral| of the motions that change the face
  std::vector<double> magnitude;  // |integral| of each motion (gyro unit x s)
  for (std::size_t k = 0; k + 1 < iv.size(); ++k) {
    MotionShape m;
    m.label = iv[k].mean.label + "-" + iv[k + 1].mean.label;
    m.from = iv[k].i1 - 1;
    m.to = iv[k + 1].i0;
    if (m.to <= m.from || m.to >= rec.size()) throw Error("procedure recognition: rests overlap or are out of order");
    m.gravity_change_deg = std::acos(std::clamp(up[k].dot(up[k + 1]), -1.0, 1.0)) / units::kDeg;
    const Eigen::Vector3d b0 = iv[k].mean.gyro, b1 = iv[k + 1].mean.gyro;
    const double t0 = rec.t[m.from], span = rec.t[m.to] - t0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double path = 0;
    for (std::size_t j = m.from; j < m.to; ++j) {
      const double dt = rec.t[j + 1] - rec.t[j];
      const Eigen::Vector3d b = b0 + (0.5 * (rec.t[j] + rec.t[j + 1]) - t0) / span * (b1 - b0);
      const Eigen::Vector3d w = M * (0.5 * (rec.gyro[j] + rec.gyro[j + 1]) - b);
      sum += w * dt;
      path += w.norm() * dt;
    }
    m.straightness = path > 0 ? sum.norm() / path : 0;
    m.axis = sum.norm() > 0 ? Eigen::Vector3d(sum.normalized()) : Eigen::Vector3d::UnitZ();
    m.body_axis = NearestAxis(m.axis, &m.body_axis_off_deg);
    if (o.gyro_scale) m.angle_rad = sum.norm();
    if (m.gravity_change_deg > o.axis_tolerance_deg) changing.push_back(sum.norm());
    magnitude.push_back(sum.norm());
    r.motions.push_back(m);
  }
  const double typical = Median(changing);
  int turn_like = 0;
  for (std::size_t k = 0; k < r.motions.size(); ++k) {
    MotionShape& m = r.motions[k];
    if (m.gravity_change_deg > o.axis_tolerance_deg) continue;
    // Back to the same gravity direction: a whole turn, or no real motion (a rest split in two).
    const bool big = m.angle_rad ? *m.angle_rad > units::kPi / 2 : typical > 0 && magnitude[k] > 1.5 * typical;
    if (!big) continue;
    ++turn_like;
    if (m.straightness < o.min_straightness) {
      m.note = fmt::format("the rotation axis wanders (straightness {:.2f}, below {:.2f}): turn about one axis at a time",
                           m.straightness, o.min_straightness);
      continue;
    }
    if (m.body_axis_off_deg > o.turn_axis_tolerance_deg) {
      m.note = fmt::format("the turn's axis is {:.0f} deg from the nearest body axis ({}): a turn about two axes at "
                           "once; turn about one body axis, that axis held still", m.body_axis_off_deg,
                           "xyz"[m.body_axis]);
      continue;
    }
    if (m.angle_rad) {
      const int n = static_cast<int>(std::lround(*m.angle_rad / (2 * units::kPi)));
      if (n < 1 || std::abs(*m.angle_rad - n * 2 * units::kPi) > o.whole_turn_tolerance_deg * units::kDeg) {
        m.note = fmt::format("the turn about {} integrates to {:.0f} deg, not a whole number of turns (within {:g} "
                             "deg); turn through 360 deg back to the start", "xyz"[m.body_axis],
                             *m.angle_rad / units::kDeg, o.whole_turn_tolerance_deg);
        continue;
      }
      m.whole_turns = n;
    } else {
      m.whole_turns = 1;  // the angle cannot be measured without a gyro scale
    }
    ++r.whole_turns;
  }

  const std::size_t R = iv.size();
  std::vector<double> durations;
  for (const auto& f : r.faces) durations.push_back(f.duration_s);
  const double med = Median(durations);
  const bool mostly_faces = r.aligned_rests * 5 >= static_cast<int>(R) * 4;
  if (turn_like > 0 && mostly_faces) {
    r.procedure = RecordedProcedure::kFerraris;
    r.reason = fmt::format("{} of {} rests lie on a face ({} of the 6 faces) and {} motion{} turn{} back to the same "
                           "face (whole turns about a body axis)", r.aligned_rests, R, r.distinct_faces, turn_like,
                           turn_like == 1 ? "" : "s", turn_like == 1 ? "s" : "");
  } else if (turn_like == 0 && R >= 6 && R < 12 && med >= o.long_rest_s) {
    r.procedure = RecordedProcedure::kSixRest;
    r.reason = fmt::format("{} long rests (median {:.0f} s, at least {:g} s) and no turns between them", R, med,
                           o.long_rest_s);
  } else if (R >= 12) {
    r.procedure = RecordedProcedure::kMultiPose;
    r.reason = fmt::format("{} rests ({} on a face) joined by general motions{}", R, r.aligned_rests,
                           turn_like ? fmt::format(" ({} back to the same face)", turn_like) : "");
  } else {
    r.reason = fmt::format("{} rests ({} on a face, {} of the 6 faces, median {:.1f} s) and {} turns back to the same "
                           "face fit no procedure: ferraris needs the six faces and a whole turn about each axis, "
                           "six-rest at least 6 rests of {:g} s or more, multi-pose at least 12 rests",
                           R, r.aligned_rests, r.distinct_faces, med, turn_like, o.long_rest_s);
  }
  return r;
}

std::string CheckProcedure(const ProcedureRecognition& r, RecordedProcedure p) {
  const std::size_t R = r.faces.size();
  if (p == RecordedProcedure::kFerraris) {
    std::vector<std::string> problems;
    bool seen[3][2] = {};
    for (const auto& f : r.faces)
      if (f.axis >= 0) seen[f.axis][f.up ? 0 : 1] = true;
    std::string missing;
    for (int a = 0; a < 3; ++a)
      for (int u = 0; u < 2; ++u)
        if (!seen[a][u]) missing += (missing.empty() ? "" : ", ") + FaceName(a, u == 0);
    if (!missing.empty())
      problems.push_back(fmt::format("{} of the six faces found; missing: {} (record a rest of a few seconds with "
                                     "each face up, the IMU against a square edge)", r.distinct_faces, missing));
    for (const auto& f : r.faces)
      if (f.axis < 0)
        problems.push_back(fmt::format("rest {} is {:.1f} deg from the nearest face: place it on a face", f.label,
                                       f.off_axis_deg));
    bool turned[3] = {};
    for (const auto& m : r.motions) {
      if (!m.note.empty()) problems.push_back(fmt::format("motion {}: {}", m.label, m.note));
      if (m.whole_turns > 0) turned[m.body_axis] = true;
    }
    std::string unturned;
    for (int a = 0; a < 3; ++a)
      if (!turned[a]) unturned += (unturned.empty() ? "" : ", ") + std::string(1, "xyz"[a]);
    if (!unturned.empty())
      problems.push_back(fmt::format("no whole turn about body axis {}: turn the IMU once through 360 deg about each "
                                     "body axis, between two rests on the same face", unturned));
    if (problems.empty()) return {};
    // The first problem on the first line (what a front end shows first), any others below.
    std::string msg = "not a complete Ferraris procedure (six faces and a whole turn about each body axis): " + problems[0];
    for (std::size_t i = 1; i < problems.size(); ++i) msg += "\n  " + problems[i];
    return msg;
  }
  if (p == RecordedProcedure::kSixRest && R < 6)
    return fmt::format("{} rests found; the six-rest procedure needs at least 6 (record each of the six positions "
                       "for a few minutes)", R);
  if (p == RecordedProcedure::kMultiPose && R < 10)
    return fmt::format("{} rests found; the multi-pose procedure needs at least 10 (imu_tk: 30 to 40 poses of a few "
                       "seconds each, with real re-orientations between them)", R);
  return {};
}

}  // namespace strapcal
