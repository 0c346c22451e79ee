#include "strapcal/time_offset.hpp"

#include <cmath>
#include <vector>

namespace strapcal {

std::optional<double> SignificantTimeOffset(const TriadCalibration& gyro) {
  if (!gyro.time_offset_s || !gyro.time_offset_sd_s) return std::nullopt;
  const double d = *gyro.time_offset_s, sd = *gyro.time_offset_sd_s;
  if (!std::isfinite(d) || !std::isfinite(sd) || !(sd > 0) || !(std::abs(d) > kTimeOffsetSignificance * sd))
    return std::nullopt;
  return d;
}

void GyroAligner::Push(const Sample& s) {
  buf_.push_back(s);
  ++pushed_;
}

bool GyroAligner::Pop(Sample* out) {
  if (next_ >= pushed_) return false;
  const Sample& me = buf_[next_ - base_];
  const double tau = me.t + offset_;
  // The first buffered sample at or after tau.
  std::size_t j = 0;
  while (j < buf_.size() && buf_[j].t < tau) ++j;
  if (j == buf_.size() && !finished_) return false;  // tau is beyond what has been pushed
  Sample s = me;
  if (j == buf_.size()) {
    s.gyro = buf_.back().gyro;
  } else if (buf_[j].t == tau) {
    s.gyro = buf_[j].gyro;  // exact: a zero offset passes samples through unchanged
  } else if (j == 0) {
    s.gyro = buf_.front().gyro;  // before the first sample kept: only at the record's start
  } else {
    const Sample &a = buf_[j - 1], &b = buf_[j];
    const double w = (tau - a.t) / (b.t - a.t);
    s.gyro = a.gyro + w * (b.gyro - a.gyro);
  }
  *out = s;
  ++next_;
  // Samples before the bracket of this tau are not needed again (tau only grows),
  // except those still to be popped.
  while (buf_.size() > 1 && base_ < next_ && buf_[1].t <= tau) {
    buf_.pop_front();
    ++base_;
  }
  return true;
}

Recording AlignGyro(const Recording& rec, double offset_s) {
  GyroAligner al(offset_s);
  std::vector<double> t;
  std::vector<Eigen::Vector3d> g, a;
  t.reserve(rec.size());
  g.reserve(rec.size());
  a.reserve(rec.size());
  Sample s;
  auto drain = [&] {
    while (al.Pop(&s)) {
      t.push_back(s.t);
      g.push_back(s.gyro);
      a.push_back(s.accel);
    }
  };
  for (std::size_t k = 0; k < rec.size(); ++k) {
    al.Push({rec.t[k], rec.gyro[k], rec.accel[k]});
    drain();
  }
  al.Finish();
  drain();
  Recording out;
  out.t = std::move(t);
  out.gyro = std::move(g);
  out.accel = std::move(a);
  out.source = rec.source;
  return out;
}

}  // namespace strapcal
