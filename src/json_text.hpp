#pragma once
// Private helper of strapcal's JSON readers (session, IMU model, procedure,
// calibration result, report): the text parsed, or an Error naming the file.
#include <fmt/format.h>

#include <Eigen/Core>
#include <cmath>
#include <nlohmann/json.hpp>
#include <string>

#include "strapcal/error.hpp"

namespace strapcal::json_text {

/// The JSON value of `text`. Throws Error "FILE: not valid JSON: ..." for a syntax
/// error and for a number too large for a double (nlohmann's out_of_range.406, e.g. 1e999).
inline nlohmann::json Parse(const std::string& text, const std::string& file) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(fmt::format("{}: not valid JSON: {}", file, e.what()));
  }
}

/// An array of 3 finite numbers; Error naming `where` and the entry otherwise.
template <typename Json>
Eigen::Vector3d Vector3(const Json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 3) throw Error(where + ": expected an array of 3 numbers");
  Eigen::Vector3d v;
  for (int i = 0; i < 3; ++i) {
    if (!j[i].is_number()) throw Error(fmt::format("{}[{}]: expected a number, got {}", where, i, j[i].dump()));
    v(i) = j[i].template get<double>();
    if (!std::isfinite(v(i))) throw Error(fmt::format("{}[{}]: not a finite number", where, i));
  }
  return v;
}

}  // namespace strapcal::json_text
