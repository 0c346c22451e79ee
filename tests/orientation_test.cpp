#include "strapcal/orientation.hpp"

#include <gtest/gtest.h>

#include "strapcal/error.hpp"

using namespace strapcal;

TEST(Orientation, LettersPutEachBodyAxisOnItsEnuAxis) {
  const Eigen::Matrix3d c = OrientationFromLetters("UNW");
  EXPECT_TRUE(c.col(0).isApprox(Eigen::Vector3d(0, 0, 1)));
  EXPECT_TRUE(c.col(1).isApprox(Eigen::Vector3d(0, 1, 0)));
  EXPECT_TRUE(c.col(2).isApprox(Eigen::Vector3d(-1, 0, 0)));
  // Gravity (up) seen in the body: x up.
  EXPECT_TRUE((c.transpose() * Eigen::Vector3d(0, 0, 1)).isApprox(Eigen::Vector3d(1, 0, 0)));
}

TEST(Orientation, AllTwentyFourLevelAttitudesRoundTripThroughLetters) {
  const std::string L = "EWNSUD";
  int n = 0;
  for (char a : L)
    for (char b : L)
      for (char c : L) {
        const std::string s{a, b, c};
        Eigen::Matrix3d m;
        try {
          m = OrientationFromLetters(s);
        } catch (const Error&) {
          continue;
        }
        ++n;
        EXPECT_NEAR(m.determinant(), 1.0, 1e-15);
        EXPECT_EQ(LettersFromOrientation(m).value_or("?"), s);
      }
  EXPECT_EQ(n, 24);
}

TEST(Orientation, RejectsALeftHandedTriadWithAClearMessage) {
  try {
    OrientationFromLetters("ENW");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "orientation \"ENW\": body x and z axes lie on the same ENU axis");
  }
  try {
    OrientationFromLetters("NEU");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "orientation \"NEU\" is left-handed (x cross y = -z); swap two letters or flip one");
  }
}

TEST(Orientation, RejectsMalformedLetters) {
  EXPECT_THROW(OrientationFromLetters("EN"), Error);
  EXPECT_THROW(OrientationFromLetters("ENX"), Error);
}

TEST(Orientation, TiltedAttitudeHasNoLetters) {
  const Eigen::Matrix3d c = RotateAboutNavAxis(OrientationFromLetters("UNW"), Eigen::Vector3d::UnitY(), 0.7853981633974483);
  EXPECT_FALSE(LettersFromOrientation(c).has_value());
}

TEST(Orientation, QuaternionRoundTripsAndRejectsNonUnitInput) {
  const Eigen::Matrix3d c = OrientationFromEuler(0.3, -0.2, 1.1);
  EXPECT_TRUE(OrientationFromQuaternion(QuaternionFromOrientation(c)).isApprox(c, 1e-14));
  EXPECT_THROW(OrientationFromQuaternion(Eigen::Vector4d(2, 0, 0, 0)), Error);
}
