#pragma once
/// @file imu_csv.hpp
/// Reader and writer of strapcal's own recording format, `imu.csv`:
/// header `t,gx,gy,gz,ax,ay,az[,temp_c]`, time in s, outputs in counts.
/// (The general readers of other formats live in their own files.)
#include <string>
#include <string_view>

#include "strapcal/recording.hpp"

namespace strapcal {

/// Reads imu.csv. Throws Error with file:line:column, what was expected and
/// what was found, for a bad header, a bad number, NaN/Inf, a wrong column
/// count, or time that does not increase.
Recording ReadImuCsv(const std::string& file);
/// The same on text already in memory; `name` stands for the file in messages.
Recording ParseImuCsv(std::string_view text, const std::string& name);

}  // namespace strapcal
