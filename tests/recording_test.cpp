// Recording columns that view a caller's memory (recording.hpp SampleColumn, ViewRecording): read in
// place, copied before any write, the owner's memory never changed, kept alive by the handle.
#include "strapcal/recording.hpp"

#include <gtest/gtest.h>

#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "strapcal/calibrate.hpp"
#include "strapcal/error.hpp"
#include "strapcal/settings.hpp"

namespace strapcal {
namespace {

TEST(RecordingColumn, AViewReadsTheOwnersMemoryAndCopiesItBeforeAWrite) {
  auto owner = std::make_shared<std::vector<double>>(std::vector<double>{1, 2, 3, 4});
  SampleColumn<double> c = SampleColumn<double>::View(owner->data(), owner->size(), owner);
  EXPECT_TRUE(c.is_view());
  EXPECT_EQ(static_cast<const SampleColumn<double>&>(c).data(), owner->data());
  SampleColumn<double> copy = c;  // a copy of a view is a view of the same memory
  EXPECT_TRUE(copy.is_view());
  EXPECT_EQ(static_cast<const SampleColumn<double>&>(copy).data(), owner->data());
  c[1] = 20;  // a write: its own storage first
  EXPECT_FALSE(c.is_view());
  EXPECT_EQ((*owner)[1], 2);
  EXPECT_EQ(c[1], 20);
  EXPECT_EQ(std::as_const(copy)[0], 1);  // non-const access counts as a write
  c.push_back(5);
  EXPECT_EQ(c.size(), 5u);
  EXPECT_EQ(c.ToVector(), (std::vector<double>{1, 20, 3, 4, 5}));
  // The handle keeps the memory alive after the owner lets go.
  std::weak_ptr<std::vector<double>> w = owner;
  owner.reset();
  EXPECT_FALSE(w.expired());
  EXPECT_EQ(std::as_const(copy)[3], 4);
  copy.clear();
  EXPECT_TRUE(w.expired());
}

TEST(RecordingColumn, ARecordingViewOfArraysCalibratesLikeTheRecordingItCameFrom) {
  SimulationSpec spec;
  spec.options.dwell_s = 60;
  spec.options.seed = 4;
  Recording rec;
  const Session s = SimulateRecording(spec, &rec, nullptr);
  // The layout a numpy (n, 3) C-contiguous float64 array has.
  const std::size_t n = rec.size();
  auto buf = std::make_shared<std::vector<double>>(7 * n);
  double* t = buf->data();
  double* g = t + n;
  double* a = g + 3 * n;
  for (std::size_t i = 0; i < n; ++i) {
    t[i] = rec.t[i];
    for (int k = 0; k < 3; ++k) {
      g[3 * i + k] = rec.gyro[i](k);
      a[3 * i + k] = rec.accel[i](k);
    }
  }
  const Recording view = ViewRecording(t, g, a, n, buf, rec.source);
  EXPECT_TRUE(view.gyro.is_view());
  CheckRecording(view);
  EXPECT_EQ(ToJson(Calibrate(s, view, CalibrateOptions{})), ToJson(Calibrate(s, rec, CalibrateOptions{})));
  g[3 * 5 + 1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(CheckRecording(view), Error);
}

}  // namespace
}  // namespace strapcal
