#pragma once
/// @file field_page.hpp
/// The page of `strapcal serve` (docs/field_session.md): one HTML document with
/// the uPlot charting library inlined (as in the report), nothing fetched from
/// the network (its Content-Security-Policy allows requests to its own server
/// only). It reads the token from its own address and sends it on every request.
#include <string>

namespace strapcal {

/// The page's HTML.
std::string FieldPageHtml();

}  // namespace strapcal
