#pragma once
/// @file fixed_text.hpp
/// Numbers as CSV text, fast: the same characters as fmt's "{}" for integers
/// and "{:.<decimals>f}" for doubles (the exact binary value rounded half to
/// even, as printf), without the per-call cost of a format string. Used for the
/// simulator's imu.csv, whose bytes for a given seed must not change.
#include <cstdint>

namespace strapcal {

/// Room for any number these functions write (sign, 20 digits, point, 9 decimals; fmt's
/// output of huge doubles goes through a larger buffer of its own).
inline constexpr int kMaxFixedTextChars = 32;

/// Writes `v` in decimal at `out`; returns the end. At most 20 characters.
char* AppendInteger(char* out, long long v);

/// Writes `v` with `decimals` (0 to 9) digits after the point, exactly as
/// fmt::format("{:.<decimals>f}", v), at `out`; returns the end. At most
/// kMaxFixedTextChars characters for |v| < 2^63; larger values and inf/nan are
/// left to fmt and need up to 330 characters of room.
char* AppendFixed(char* out, double v, int decimals);

}  // namespace strapcal
