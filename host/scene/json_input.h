#pragma once
// Reading JSON input files (scenes, camera paths) with errors a person can act on: the file,
// and for broken syntax the line and column.
#include <string>

#include <nlohmann/json.hpp>

namespace tinviz {

// Parses `text`; a syntax error becomes tinviz::Error "origin: JSON syntax error at line L,
// column C: detail", other parser errors (a number beyond double's range) "origin: JSON error: ...".
nlohmann::json parseJson(const std::string& text, const std::string& origin);

// The whole file as text; `what` names it in the error ("scene file", "path file").
std::string readTextFile(const std::string& path, const std::string& what);

}  // namespace tinviz
