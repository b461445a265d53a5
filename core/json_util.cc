#include "core/json_util.h"

#include <algorithm>

namespace fingersynth {

absl::StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& name) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error& e) {
    // e.byte is the 1-based offset of the offending byte; turn it into a line and column.
    const size_t at = std::min<size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
    size_t line = 1, column = 1;
    for (size_t i = 0; i < at; ++i) {
      if (text[i] == '\n') {
        ++line;
        column = 1;
      } else {
        ++column;
      }
    }
    return absl::InvalidArgumentError(
        absl::StrCat(name, ":", line, ":", column, ": not valid JSON (", e.what(), ")"));
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": not valid JSON (", e.what(), ")"));
  }
}

JsonFields::JsonFields(const nlohmann::json& object, std::string context)
    : object_(object), context_(std::move(context)) {}

std::string JsonFields::Context(const char* key) const { return absl::StrCat(context_, ": ", key); }

const nlohmann::json* JsonFields::Find(const char* key) {
  seen_.emplace_back(key);
  if (!object_.is_object()) return nullptr;
  auto it = object_.find(key);
  return it == object_.end() ? nullptr : &*it;
}

absl::Status JsonFields::Number(const char* key, double* out, double min, double max) {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  const nlohmann::json* v = Find(key);
  if (v == nullptr) return absl::OkStatus();
  if (!v->is_number()) return absl::InvalidArgumentError(Context(key) + ": must be a number");
  const double x = v->get<double>();
  if (!(x >= min && x <= max)) {
    return absl::InvalidArgumentError(
        absl::StrCat(Context(key), ": ", x, " is outside [", min, ", ", max, "]"));
  }
  *out = x;
  return absl::OkStatus();
}

absl::Status JsonFields::Integer(const char* key, int* out, int min, int max) {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  const nlohmann::json* v = Find(key);
  if (v == nullptr) return absl::OkStatus();
  if (!v->is_number_integer()) {
    return absl::InvalidArgumentError(Context(key) + ": must be an integer");
  }
  const int64_t x = v->get<int64_t>();
  if (x < min || x > max) {
    return absl::InvalidArgumentError(
        absl::StrCat(Context(key), ": ", x, " is outside [", min, ", ", max, "]"));
  }
  *out = static_cast<int>(x);
  return absl::OkStatus();
}

absl::Status JsonFields::Bool(const char* key, bool* out) {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  const nlohmann::json* v = Find(key);
  if (v == nullptr) return absl::OkStatus();
  if (!v->is_boolean()) return absl::InvalidArgumentError(Context(key) + ": must be true or false");
  *out = v->get<bool>();
  return absl::OkStatus();
}

absl::Status JsonFields::String(const char* key, std::string* out) {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  const nlohmann::json* v = Find(key);
  if (v == nullptr) return absl::OkStatus();
  if (!v->is_string()) return absl::InvalidArgumentError(Context(key) + ": must be a string");
  *out = v->get<std::string>();
  return absl::OkStatus();
}

absl::StatusOr<const nlohmann::json*> JsonFields::Object(const char* key) {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  const nlohmann::json* v = Find(key);
  if (v != nullptr && !v->is_object()) {
    return absl::InvalidArgumentError(Context(key) + ": must be an object");
  }
  return v;
}

absl::Status JsonFields::Finish() const {
  if (!object_.is_object()) return absl::InvalidArgumentError(context_ + ": must be an object");
  for (auto it = object_.begin(); it != object_.end(); ++it) {
    if (it.key() == "$comment") continue;
    if (std::find(seen_.begin(), seen_.end(), it.key()) == seen_.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(context_, ": unknown member \"", it.key(), "\""));
    }
  }
  return absl::OkStatus();
}

}  // namespace fingersynth
