#include "strapcal/rng.hpp"

#include <gtest/gtest.h>

#include <vector>

using strapcal::Rng;

TEST(Rng, GaussiansGiveTheValuesOfThatManyGaussianCallsInAnyBatchSizes) {
  // Batch sizes around the 64-pair block and odd ones (a spare carried over).
  const std::size_t sizes[] = {0, 1, 2, 3, 5, 63, 64, 65, 127, 128, 129, 256, 1, 1000, 7, 4096};
  Rng one(42), batch(42);
  std::vector<double> got;
  for (std::size_t n : sizes) {
    got.assign(n, 0.0);
    batch.Gaussians(got.data(), n);
    for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(got[i], one.Gaussian()) << "batch of " << n << ", value " << i;
    ASSERT_EQ(batch.Gaussian(), one.Gaussian()) << "a single call after a batch of " << n;
  }
  EXPECT_EQ(batch.NextU64(), one.NextU64());  // the same state afterwards
}
