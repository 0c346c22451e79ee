#include "strapcal/units.hpp"

#include <fmt/format.h>

#include "strapcal/error.hpp"

namespace strapcal {

const char* ToString(TimeUnit u) {
  switch (u) {
    case TimeUnit::kS: return "s";
    case TimeUnit::kMs: return "ms";
    case TimeUnit::kUs: return "us";
    case TimeUnit::kNs: return "ns";
    case TimeUnit::kSamples: return "samples";
  }
  return "?";
}

TimeUnit ParseTimeUnit(const std::string& s) {
  if (s == "s") return TimeUnit::kS;
  if (s == "ms") return TimeUnit::kMs;
  if (s == "us" || s == "\xC2\xB5s" || s == "\xCE\xBCs") return TimeUnit::kUs;
  if (s == "ns") return TimeUnit::kNs;
  if (s == "samples" || s == "sample") return TimeUnit::kSamples;
  throw UsageError(fmt::format("unknown time unit \"{}\"; expected s, ms, us, ns or samples (a sample counter, with "
                               "--rate HZ)", s));
}

double SecondsPer(TimeUnit u) {
  switch (u) {
    case TimeUnit::kS: return 1.0;
    case TimeUnit::kMs: return 1e-3;
    case TimeUnit::kUs: return 1e-6;
    case TimeUnit::kNs: return 1e-9;
    case TimeUnit::kSamples: return 0.0;
  }
  return 1.0;
}

const char* ToString(ValueUnit u) {
  switch (u) {
    case ValueUnit::kCounts: return "counts";
    case ValueUnit::kRadPerS: return "rad/s";
    case ValueUnit::kDegPerS: return "deg/s";
    case ValueUnit::kDegPerH: return "deg/h";
    case ValueUnit::kMPerS2: return "m/s^2";
    case ValueUnit::kG: return "g";
    case ValueUnit::kMilliG: return "mg";
    case ValueUnit::kMicroG: return "ug";
  }
  return "?";
}

ValueUnit ParseValueUnit(const std::string& s) {
  if (s == "counts" || s == "count") return ValueUnit::kCounts;
  if (s == "rad/s") return ValueUnit::kRadPerS;
  if (s == "deg/s") return ValueUnit::kDegPerS;
  if (s == "deg/h") return ValueUnit::kDegPerH;
  if (s == "m/s^2" || s == "m/s2" || s == "mps2") return ValueUnit::kMPerS2;
  if (s == "g") return ValueUnit::kG;
  if (s == "mg") return ValueUnit::kMilliG;
  if (s == "ug" || s == "\xC2\xB5g" || s == "\xCE\xBCg") return ValueUnit::kMicroG;
  throw UsageError(fmt::format("unknown unit \"{}\"; expected counts, rad/s, deg/s, deg/h (gyros) or m/s^2, g, mg, ug "
                               "(accelerometers)", s));
}

double SiPer(ValueUnit u) {
  switch (u) {
    case ValueUnit::kCounts: return 1.0;
    case ValueUnit::kRadPerS: return 1.0;
    case ValueUnit::kDegPerS: return units::kDeg;
    case ValueUnit::kDegPerH: return units::kDegPerHour;
    case ValueUnit::kMPerS2: return 1.0;
    case ValueUnit::kG: return units::kStandardGravity;
    case ValueUnit::kMilliG: return units::kMilliG;
    case ValueUnit::kMicroG: return units::kMicroG;
  }
  return 1.0;
}

bool IsGyroUnit(ValueUnit u) {
  return u == ValueUnit::kCounts || u == ValueUnit::kRadPerS || u == ValueUnit::kDegPerS || u == ValueUnit::kDegPerH;
}

bool IsAccelUnit(ValueUnit u) {
  return u == ValueUnit::kCounts || u == ValueUnit::kMPerS2 || u == ValueUnit::kG || u == ValueUnit::kMilliG ||
         u == ValueUnit::kMicroG;
}

const char* UnitWords(bool gyro) { return gyro ? "counts, rad/s, deg/s or deg/h" : "counts, m/s^2, g, mg or ug"; }

}  // namespace strapcal
