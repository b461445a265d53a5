// JSON parsing with errors that name the file, line and column (nlohmann::json behind our
// interface).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "core/status.h"

namespace fingersynth {

// Deepest nesting of arrays and objects ParseJson accepts. nlohmann::json parses any depth, but
// its serializer and copies recurse once per level, so a file of a few hundred thousand '[' would
// overflow the stack later (an inline take of a manifest is dumped). Real files nest < 10 deep.
inline constexpr int kMaxJsonDepth = 256;

// Parses JSON text; on failure: InvalidArgument "name:LINE:COLUMN: not valid JSON (<parser
// message>)", "name:LINE:COLUMN: JSON nested deeper than kMaxJsonDepth levels", or "name: /a/3/b:
// the key "k" appears twice in one object" (RFC 8259 leaves duplicates to the reader; nlohmann
// would keep the last silently, so a file edited by hand could mean something it does not say).
absl::StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& name);

// The depth check of ParseJson alone, for JSON that another parser reads (tinygltf's, for glTF):
// OK, or InvalidArgument "name:LINE:COLUMN: JSON nested deeper than kMaxJsonDepth levels".
// Counts brackets outside strings only: text that is not JSON is left for the parser to name.
absl::Status CheckJsonDepth(std::string_view text, const std::string& name);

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
