// JSON parsing with errors that name the file, line and column (nlohmann::json behind our
// interface).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace fingersynth {

// Parses JSON text; on failure: InvalidArgument "name:LINE:COLUMN: not valid JSON (<parser
// message>)".
absl::StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& name);

// Strict reader of an options object: each call reads one optional member (leaving the output
// untouched when absent) and checks its type and range; Finish() rejects members nobody asked for.
// Errors name the context and the member ("db.manifest.json: build.features.samples: ...").
class JsonFields {
 public:
  // `object` must outlive the reader. A non-object gives an error from every call.
  JsonFields(const nlohmann::json& object, std::string context);
  absl::Status Number(const char* key, double* out, double min, double max);
  absl::Status Integer(const char* key, int* out, int min, int max);
  absl::Status Bool(const char* key, bool* out);
  absl::Status String(const char* key, std::string* out);
  // The member as a sub-object (nullptr when absent); an error when present but not an object.
  absl::StatusOr<const nlohmann::json*> Object(const char* key);
  std::string Context(const char* key) const;  // "context: key"
  // Declares a member as handled elsewhere (so Finish() accepts it).
  void Mark(const char* key) { seen_.emplace_back(key); }
  absl::Status Finish() const;

 private:
  const nlohmann::json* Find(const char* key);
  const nlohmann::json& object_;
  std::string context_;
  std::vector<std::string> seen_;
};

}  // namespace fingersynth
