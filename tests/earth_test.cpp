#include "strapcal/earth.hpp"

#include <gtest/gtest.h>

#include "strapcal/error.hpp"

using strapcal::NormalGravity;
using strapcal::Site;

TEST(NormalGravity, MatchesTheWgs84ReferenceValuesToOneMicroMetrePerSecondSquared) {
  EXPECT_NEAR(NormalGravity(43.88, 220.0), 9.804506, 1e-6);
  EXPECT_NEAR(NormalGravity(45.0, 0.0), 9.806198, 1e-6);
  EXPECT_NEAR(NormalGravity(34.0, 0.0), 9.796492, 1e-6);
}

TEST(NormalGravity, DecreasesWithHeightByAbout0Point3086MilligalPerMetre) {
  const double d = NormalGravity(45.0, 0.0) - NormalGravity(45.0, 100.0);
  EXPECT_NEAR(d / 100.0, 3.086e-6, 0.01e-6);
}

TEST(Site, UsesTheMeasuredGravityWhenGiven) {
  const Site s = Site::At(43.88, 220.0, 9.81744);
  EXPECT_DOUBLE_EQ(s.gravity_mps2, 9.81744);
  EXPECT_TRUE(s.gravity_measured);
}

TEST(Site, EarthRateComponentsAreOmegaCosAndSinLatitude) {
  const Site s = Site::At(43.88, 220.0);
  const Eigen::Vector3d w = s.EarthRateEnu();
  EXPECT_DOUBLE_EQ(w.x(), 0.0);
  EXPECT_NEAR(w.y(), 7.2921150e-5 * 0.72079311, 1e-10);
  EXPECT_NEAR(w.z(), 7.2921150e-5 * 0.69315027, 1e-10);
  EXPECT_NEAR(w.norm(), strapcal::kEarthRate, 1e-18);
}

TEST(Site, RejectsALatitudeOutsideMinus90To90Degrees) {
  try {
    Site::At(91.0, 0.0);
    FAIL() << "no error";
  } catch (const strapcal::Error& e) {
    EXPECT_STREQ(e.what(), "latitude 91 deg is not in [-90, 90] deg");
  }
}

TEST(Site, RejectsAGravityOverrideThatIsNotOnEarth) {
  EXPECT_THROW(Site::At(45.0, 0.0, 1.0), strapcal::Error);
}
