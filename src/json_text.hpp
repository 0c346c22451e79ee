#pragma once
// Private helper of strapcal's JSON readers (session, IMU model, procedure,
// calibration result, report): the text parsed, or an Error naming the file.
#include <fmt/format.h>

#include <Eigen/Core>
#include <cmath>
#include <nlohmann/json.hpp>
#include <algorithm>
#include <string>
#include <string_view>

#include "strapcal/error.hpp"
#include "strapcal/printable.hpp"

namespace strapcal::json_text {

/// The JSON value of `text`. Throws Error "FILE:LINE:COLUMN: not valid JSON: ..."
/// for a syntax error (what was found, escaped and cut: never the JSON library's
/// own text) and for a number too large for a double (e.g. 1e999).
inline nlohmann::json Parse(const std::string& text, const std::string& file) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    if (text.find_first_not_of(" \t\r\n") == std::string::npos)
      throw Error(fmt::format("{}: empty file; expected a JSON object", file));
    const std::size_t at = std::min<std::size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
    long line = 1, column = 1;
    for (std::size_t i = 0; i < at; ++i) {
      if (text[i] == '\n') ++line, column = 1;
      else ++column;
    }
    if (at >= text.size())
      throw Error(file, line, column, "not valid JSON: the text ends early (a missing \"}\", \"]\" or quote?)");
    // The token that failed: from its start (the last delimiter before it) to the next one.
    std::size_t from = at;
    while (from > 0 && std::string_view(" \t\r\n,:[]{}").find(text[from - 1]) == std::string_view::npos) --from;
    std::size_t to = at + 1;
    while (to < text.size() && std::string_view(" \t\r\n,:[]{}").find(text[to]) == std::string_view::npos) ++to;
    throw Error(file, line, static_cast<long>(column - (at - from)),
                fmt::format("not valid JSON: expected a value (object, array, string, number, true, false or null) or "
                            "punctuation, found \"{}\"",
                            Printable(std::string_view(text).substr(from, to - from))));
  } catch (const nlohmann::json::out_of_range&) {
    throw Error(fmt::format("{}: not valid JSON: a number too large for a double (beyond 1.8e308)", file));
  } catch (const nlohmann::json::exception&) {
    throw Error(fmt::format("{}: not valid JSON", file));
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
