#include "strapcal/orientation.hpp"

#include <Eigen/Dense>
#include <cctype>
#include <cmath>
#include <fmt/format.h>

#include "strapcal/error.hpp"

namespace strapcal {

Eigen::Vector3d EnuAxis(char c) {
  switch (c) {
    case 'E': return {1, 0, 0};
    case 'W': return {-1, 0, 0};
    case 'N': return {0, 1, 0};
    case 'S': return {0, -1, 0};
    case 'U': return {0, 0, 1};
    case 'D': return {0, 0, -1};
    default: throw Error(fmt::format("'{}' is not an ENU letter; expected one of E W N S U D", c));
  }
}

Eigen::Matrix3d OrientationFromLetters(std::string_view letters) {
  const std::string s(letters);
  if (s.size() != 3)
    throw Error(fmt::format("orientation \"{}\": expected 3 ENU letters for body x, y, z (e.g. ENU, UNW), got {}",
                            s, s.size()));
  Eigen::Matrix3d c;
  for (int j = 0; j < 3; ++j) {
    const char u = static_cast<char>(std::toupper(static_cast<unsigned char>(s[j])));
    if (std::string_view("EWNSUD").find(u) == std::string_view::npos)
      throw Error(fmt::format("orientation \"{}\": letter {} '{}' is not one of E W N S U D", s, j + 1, s[j]));
    c.col(j) = EnuAxis(u);
  }
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      if (std::abs(c.col(i).dot(c.col(j))) > 0.5)
        throw Error(fmt::format("orientation \"{}\": body {} and {} axes lie on the same ENU axis", s, "xyz"[i],
                                "xyz"[j]));
  if (c.determinant() < 0)
    throw Error(fmt::format("orientation \"{}\" is left-handed (x cross y = -z); swap two letters or flip one", s));
  return c;
}

std::optional<std::string> LettersFromOrientation(const Eigen::Matrix3d& c, double tol) {
  static const char kPos[3] = {'E', 'N', 'U'}, kNeg[3] = {'W', 'S', 'D'};
  std::string out;
  for (int j = 0; j < 3; ++j) {
    Eigen::Index k;
    c.col(j).cwiseAbs().maxCoeff(&k);
    const double v = c(k, j);
    if ((Eigen::Vector3d(c.col(j)) - Eigen::Vector3d::Unit(k) * (v > 0 ? 1.0 : -1.0)).norm() > tol)
      return std::nullopt;
    out += v > 0 ? kPos[k] : kNeg[k];
  }
  return out;
}

Eigen::Matrix3d RotationAbout(const Eigen::Vector3d& axis, double angle) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

Eigen::Matrix3d OrientationFromEuler(double yaw, double pitch, double roll) {
  return RotationAbout(Eigen::Vector3d::UnitZ(), yaw) * RotationAbout(Eigen::Vector3d::UnitX(), pitch) *
         RotationAbout(Eigen::Vector3d::UnitY(), roll);
}

Eigen::Matrix3d OrientationFromQuaternion(const Eigen::Vector4d& q) {
  const double n = q.norm();
  if (!std::isfinite(n) || std::abs(n - 1.0) > 1e-3)
    throw Error(fmt::format("quaternion [{}, {}, {}, {}] has norm {}; expected a unit quaternion [w, x, y, z]", q(0),
                            q(1), q(2), q(3), n));
  return Eigen::Quaterniond(q(0) / n, q(1) / n, q(2) / n, q(3) / n).toRotationMatrix();
}

Eigen::Vector4d QuaternionFromOrientation(const Eigen::Matrix3d& c) {
  Eigen::Quaterniond q(c);
  q.normalize();
  if (q.w() < 0) q.coeffs() *= -1.0;
  return {q.w(), q.x(), q.y(), q.z()};
}

Eigen::Matrix3d RotateAboutNavAxis(const Eigen::Matrix3d& c, const Eigen::Vector3d& axis_n, double angle) {
  return RotationAbout(axis_n, angle) * c;
}

Eigen::Matrix3d RotateAboutBodyAxis(const Eigen::Matrix3d& c, const Eigen::Vector3d& axis_b, double angle) {
  return c * RotationAbout(axis_b, angle);
}

Eigen::Matrix3d SmallRotation(const Eigen::Vector3d& d) {
  const double a = d.norm();
  if (a == 0.0) return Eigen::Matrix3d::Identity();
  return RotationAbout(d / a, a);
}

}  // namespace strapcal
