#pragma once
/// @file orientation.hpp
/// Body attitudes relative to the local ENU navigation frame, as the DCM
/// C_b^n (body to navigation): column j is body axis j written in ENU.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <string_view>

namespace strapcal {

/// Attitude from ENU letters for the body x, y, z axes, e.g. "ENU" (x East,
/// y North, z Up), "UNW" (x Up, y North, z West). Letters: E W N S U D.
/// Throws Error for malformed strings (length, unknown letter, two letters on
/// one axis) and for left-handed triads, naming what is wrong.
Eigen::Matrix3d OrientationFromLetters(std::string_view letters);

/// The ENU letters of a level attitude (every body axis along +-E, N, U),
/// or nullopt when the attitude is not level to within `tolerance_rad`.
std::optional<std::string> LettersFromOrientation(const Eigen::Matrix3d& c_b_n,
                                                  double tolerance_rad = 1e-9);

/// Attitude from Euler angles in the ENU convention used by PSINS:
/// C_b^n = Rz(yaw) Rx(pitch) Ry(roll), yaw positive counter-clockwise from
/// North seen from above (rad).
Eigen::Matrix3d OrientationFromEuler(double yaw_rad, double pitch_rad, double roll_rad);

/// Attitude from a unit quaternion q = [w, x, y, z] of C_b^n (normalized here).
/// Throws Error for a quaternion whose norm is not within 1e-3 of 1.
Eigen::Matrix3d OrientationFromQuaternion(const Eigen::Vector4d& wxyz);
/// Quaternion [w, x, y, z] of a DCM, w >= 0.
Eigen::Vector4d QuaternionFromOrientation(const Eigen::Matrix3d& c_b_n);

/// Rotation by `angle_rad` about the unit vector `axis` (right hand), as a DCM.
Eigen::Matrix3d RotationAbout(const Eigen::Vector3d& axis, double angle_rad);

/// Turns the body about an axis fixed in the navigation frame:
/// C' = R(axis_n, angle) C.
Eigen::Matrix3d RotateAboutNavAxis(const Eigen::Matrix3d& c_b_n, const Eigen::Vector3d& axis_n, double angle_rad);
/// Turns the body about one of its own axes: C' = C R(axis_b, angle).
Eigen::Matrix3d RotateAboutBodyAxis(const Eigen::Matrix3d& c_b_n, const Eigen::Vector3d& axis_b, double angle_rad);

/// Small rotation exp([dtheta x]) (rad), for table and placement errors.
Eigen::Matrix3d SmallRotation(const Eigen::Vector3d& dtheta_rad);

/// Unit vector of an ENU letter (E W N S U D); throws Error for others.
Eigen::Vector3d EnuAxis(char letter);

}  // namespace strapcal
