// JSON parsing with errors that name the file, line and column (nlohmann::json behind our
// interface).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "core/status.h"

namespace fingersynth {

// Parses JSON text; on failure: InvalidArgument "name:LINE:COLUMN: not valid JSON (<parser
// message>)".
absl::StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& name);

}  // namespace fingersynth
