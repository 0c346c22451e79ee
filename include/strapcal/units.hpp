#pragma once
/// @file units.hpp
/// Conversions between SI (used everywhere inside strapcal) and the
/// engineering units shown at the edges. Multiply an SI value by
/// `k<Unit>PerSI`-style factors, or use the named helpers.
#include <numbers>

namespace strapcal::units {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kDeg = kPi / 180.0;             ///< one degree (rad)
inline constexpr double kArcsec = kDeg / 3600.0;        ///< one arc second (rad)
inline constexpr double kDegPerHour = kDeg / 3600.0;    ///< one deg/h (rad/s)
inline constexpr double kDegPerSqrtHour = kDeg / 60.0;  ///< one deg/sqrt(h) (rad/sqrt(s))
inline constexpr double kStandardGravity = 9.80665;     ///< 1 g (m/s^2), for ug and mg only
inline constexpr double kMicroG = 1e-6 * kStandardGravity;  ///< one ug (m/s^2)
inline constexpr double kMilliG = 1e-3 * kStandardGravity;  ///< one mg (m/s^2)
inline constexpr double kPpm = 1e-6;                    ///< one part per million (1)

inline constexpr double DegToRad(double deg) { return deg * kDeg; }
inline constexpr double RadToDeg(double rad) { return rad / kDeg; }
inline constexpr double RadpsToDegph(double radps) { return radps / kDegPerHour; }
inline constexpr double DegphToRadps(double degph) { return degph * kDegPerHour; }
inline constexpr double MpssToMicroG(double mpss) { return mpss / kMicroG; }

}  // namespace strapcal::units
