#pragma once
/// @file earth.hpp
/// Earth model: WGS-84 normal gravity and Earth rate at a site.
#include <Eigen/Core>
#include <optional>

namespace strapcal {

/// Earth rotation rate, WGS-84 (rad/s).
inline constexpr double kEarthRate = 7.2921150e-5;

/// WGS-84 normal gravity (Somigliana closed form with the second-order
/// height term, docs/theory.md §1.3), accurate to ~1e-6 m/s^2 below 10 km.
/// @param latitude_deg geodetic latitude (degrees, in [-90, 90]).
/// @param height_m height above the ellipsoid (m).
/// @return magnitude of normal gravity (m/s^2).
double NormalGravity(double latitude_deg, double height_m);

/// A test site. `gravity_mps2` is normal gravity unless the user gave a
/// measured local value (then `gravity_measured` is true).
struct Site {
  double latitude_deg = 0.0;          ///< geodetic latitude (degrees)
  double height_m = 0.0;              ///< height above the ellipsoid (m)
  double gravity_mps2 = 0.0;          ///< local gravity magnitude (m/s^2)
  double earth_rate_radps = kEarthRate;  ///< Earth rate (rad/s)
  bool gravity_measured = false;      ///< true when g was given by the user

  /// A site with normal gravity, or the override `gravity_mps2` when given.
  /// Throws Error for a latitude outside [-90, 90] or a non-positive g.
  static Site At(double latitude_deg, double height_m,
                 std::optional<double> gravity_mps2 = std::nullopt);

  /// Earth rate in the ENU navigation frame: Omega [0, cos L, sin L] (rad/s).
  Eigen::Vector3d EarthRateEnu() const;
  /// Specific force at rest in ENU: [0, 0, g] (m/s^2); it points up.
  Eigen::Vector3d SpecificForceEnu() const;
};

}  // namespace strapcal
