#pragma once
/// @file imu_csv.hpp
/// strapcal's own recording format, `imu.csv` (header `t,gx,gy,gz,ax,ay,az`
/// and optional other columns such as `temp_c`, time in s, outputs in
/// counts): thin calls of the one reader (reader.hpp) with its preset
/// ImuCsvReaderOptions().
#include <string>
#include <string_view>

#include "strapcal/recording.hpp"

namespace strapcal {

/// Reads imu.csv. Throws Error with file:line:column, the column, what was
/// expected and what was found, for a bad header, a bad number, NaN/Inf, a
/// wrong column count, or time that does not increase.
Recording ReadImuCsv(const std::string& file);
/// The same on text already in memory; `name` stands for the file in messages.
Recording ParseImuCsv(std::string_view text, const std::string& name);

}  // namespace strapcal
