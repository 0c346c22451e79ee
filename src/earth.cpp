#include "strapcal/earth.hpp"

#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"
#include "strapcal/units.hpp"

namespace strapcal {

double NormalGravity(double latitude_deg, double height_m) {
  // WGS-84 defining constants and the Somigliana closed form (docs/theory.md §1.3).
  constexpr double a = 6378137.0;              // semi-major axis (m)
  constexpr double f = 1.0 / 298.257223563;    // flattening
  constexpr double m = 0.00344978650684;       // omega^2 a^2 b / GM
  constexpr double gamma_e = 9.7803253359;     // normal gravity at the equator (m/s^2)
  constexpr double k = 0.00193185265241;       // Somigliana constant
  constexpr double e2 = 0.00669437999013;      // first eccentricity squared
  const double s = std::sin(units::DegToRad(latitude_deg));
  const double s2 = s * s;
  const double gamma0 = gamma_e * (1.0 + k * s2) / std::sqrt(1.0 - e2 * s2);
  return gamma0 * (1.0 - 2.0 / a * (1.0 + f + m - 2.0 * f * s2) * height_m + 3.0 * height_m * height_m / (a * a));
}

Site Site::At(double latitude_deg, double height_m, std::optional<double> gravity_mps2) {
  if (!std::isfinite(latitude_deg) || latitude_deg < -90.0 || latitude_deg > 90.0)
    throw Error(fmt::format("latitude {} deg is not in [-90, 90] deg", latitude_deg));
  if (!std::isfinite(height_m) || height_m < -12000.0 || height_m > 100000.0)
    throw Error(fmt::format("height {} m is not in [-12000, 100000] m", height_m));
  Site site;
  site.latitude_deg = latitude_deg;
  site.height_m = height_m;
  if (gravity_mps2) {
    if (!std::isfinite(*gravity_mps2) || *gravity_mps2 < 9.7 || *gravity_mps2 > 9.9)
      throw Error(fmt::format("gravity {} m/s^2 is not a local gravity on Earth; expected 9.7 to 9.9 m/s^2",
                              *gravity_mps2));
    site.gravity_mps2 = *gravity_mps2;
    site.gravity_measured = true;
  } else {
    site.gravity_mps2 = NormalGravity(latitude_deg, height_m);
  }
  return site;
}

Eigen::Vector3d Site::EarthRateEnu() const {
  const double lat = units::DegToRad(latitude_deg);
  return earth_rate_radps * Eigen::Vector3d(0.0, std::cos(lat), std::sin(lat));
}

Eigen::Vector3d Site::SpecificForceEnu() const { return Eigen::Vector3d(0.0, 0.0, gravity_mps2); }

}  // namespace strapcal
