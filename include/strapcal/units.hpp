#pragma once
/// @file units.hpp
/// Conversions between SI (used everywhere inside strapcal) and the
/// engineering units shown at the edges. Multiply an SI value by
/// `k<Unit>PerSI`-style factors, or use the named helpers. The unit words a
/// user types (`--gyro-unit deg/s`, `--time-unit ms`, ...) are listed once
/// here, for every command that reads a recording.
#include <numbers>
#include <string>

namespace strapcal::units {

inline constexpr double kPi = std::numbers::pi;
inline constexpr double kDeg = kPi / 180.0;             ///< one degree (rad)
inline constexpr double kArcsec = kDeg / 3600.0;        ///< one arc second (rad)
inline constexpr double kDegPerHour = kDeg / 3600.0;    ///< one deg/h (rad/s)
inline constexpr double kDegPerSqrtHour = kDeg / 60.0;  ///< one deg/sqrt(h) (rad/sqrt(s))
inline constexpr double kStandardGravity = 9.80665;     ///< 1 g (m/s^2), the datasheet meaning of "g"
inline constexpr double kMicroG = 1e-6 * kStandardGravity;  ///< one ug (m/s^2)
inline constexpr double kMilliG = 1e-3 * kStandardGravity;  ///< one mg (m/s^2)
inline constexpr double kPpm = 1e-6;                    ///< one part per million (1)

inline constexpr double DegToRad(double deg) { return deg * kDeg; }
inline constexpr double RadToDeg(double rad) { return rad / kDeg; }
inline constexpr double RadpsToDegph(double radps) { return radps / kDegPerHour; }
inline constexpr double DegphToRadps(double degph) { return degph * kDegPerHour; }
inline constexpr double MpssToMicroG(double mpss) { return mpss / kMicroG; }

}  // namespace strapcal::units

namespace strapcal {

/// Unit of a time column. kSamples: a sample counter, turned into seconds
/// by a sample rate (the reader's `rate_hz`).
enum class TimeUnit { kS, kMs, kUs, kNs, kSamples };
const char* ToString(TimeUnit u);              ///< "s", "ms", "us", "ns", "samples"
TimeUnit ParseTimeUnit(const std::string& s);  ///< also "µs"; throws UsageError naming the words
/// Seconds per unit: 1, 1e-3, 1e-6, 1e-9 (s); kSamples: 0 (it needs a rate).
double SecondsPer(TimeUnit u);

/// Unit of a sensor column: counts (device units, kept as they are), rates
/// for gyros, specific force for accelerometers.
enum class ValueUnit { kCounts, kRadPerS, kDegPerS, kDegPerH, kMPerS2, kG, kMilliG, kMicroG };
/// "counts", "rad/s", "deg/s", "deg/h", "m/s^2", "g", "mg", "ug".
const char* ToString(ValueUnit u);
/// Parses the words of ToString (also "m/s2", "mps2", "µg"); throws UsageError.
ValueUnit ParseValueUnit(const std::string& s);
/// SI value of one unit: rad/s for gyro units, m/s^2 for accel units, 1 for counts.
double SiPer(ValueUnit u);
/// True for units a gyro column can have (counts counts as both).
bool IsGyroUnit(ValueUnit u);
/// True for units an accelerometer column can have.
bool IsAccelUnit(ValueUnit u);
/// The accepted words, for messages: "counts, rad/s, deg/s or deg/h" (gyro) or
/// "counts, m/s^2, g, mg or ug" (accel).
const char* UnitWords(bool gyro);

}  // namespace strapcal
