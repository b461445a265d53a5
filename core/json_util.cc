#include "core/json_util.h"

#include <algorithm>
#include <set>

namespace fingersynth {

namespace {

// "LINE:COLUMN" (1-based) of byte `at` of the text.
std::string Position(std::string_view text, size_t at) {
  size_t line = 1, column = 1;
  for (size_t i = 0; i < at && i < text.size(); ++i) {
    if (text[i] == '\n') {
      ++line;
      column = 1;
    } else {
      ++column;
    }
  }
  return absl::StrCat(line, ":", column);
}

// The offset of the bracket that opens level kMaxJsonDepth + 1 (outside strings), or npos. Text
// that is not JSON is left for the parser to name.
size_t TooDeepAt(std::string_view text) {
  int depth = 0;
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') {
        ++i;
      } else if (c == '"') {
        in_string = false;
      }
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > kMaxJsonDepth) return i;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return std::string_view::npos;
}

// Finds keys that appear twice in one object while nlohmann parses (its parser callback), and names
// where as a JSON pointer ("/takes/3/name").
class DuplicateKeyCheck {
 public:
  struct Found {
    std::string pointer, key;
  };
  bool operator()(int /*depth*/, nlohmann::json::parse_event_t event, nlohmann::json& parsed) {
    using E = nlohmann::json::parse_event_t;
    switch (event) {
      case E::object_start:
      case E::array_start:
        stack_.push_back({event == E::object_start, ChildSegment(), {}, {}, 0});
        break;
      case E::object_end:
      case E::array_end:
        if (!stack_.empty()) stack_.pop_back();
        break;
      case E::key:
        if (!stack_.empty()) {
          Frame& f = stack_.back();
          f.last_key = parsed.get<std::string>();
          if (!f.keys.insert(f.last_key).second) throw Found{Pointer(), f.last_key};
        }
        break;
      case E::value:
        if (!stack_.empty() && !stack_.back().is_object) ++stack_.back().count;
        break;
    }
    return true;
  }

 private:
  struct Frame {
    bool is_object;
    std::string segment;  // this container's key or index in its parent
    std::set<std::string> keys;
    std::string last_key;
    size_t count;  // elements so far (arrays)
  };
  std::string ChildSegment() {
    if (stack_.empty()) return {};
    Frame& f = stack_.back();
    return f.is_object ? f.last_key : std::to_string(f.count++);
  }
  std::string Pointer() const {
    std::string out;
    for (size_t i = 1; i < stack_.size(); ++i) absl::StrAppend(&out, "/", stack_[i].segment);
    return out.empty() ? "/" : out;
  }
  std::vector<Frame> stack_;
};

}  // namespace

absl::Status CheckJsonDepth(std::string_view text, const std::string& name) {
  if (const size_t deep = TooDeepAt(text); deep != std::string_view::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        name, ":", Position(text, deep), ": JSON nested deeper than ", kMaxJsonDepth, " levels"));
  }
  return absl::OkStatus();
}

absl::StatusOr<nlohmann::json> ParseJson(std::string_view text, const std::string& name) {
  FS_RETURN_IF_ERROR(CheckJsonDepth(text, name));
  try {
    return nlohmann::json::parse(text, DuplicateKeyCheck());
  } catch (const DuplicateKeyCheck::Found& d) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": ", d.pointer, ": the key \"", d.key,
                                                   "\" appears twice in one object"));
  } catch (const nlohmann::json::parse_error& e) {
    // e.byte is the 1-based offset of the offending byte.
    const size_t at = std::min<size_t>(e.byte > 0 ? e.byte - 1 : 0, text.size());
    return absl::InvalidArgumentError(
        absl::StrCat(name, ":", Position(text, at), ": not valid JSON (", e.what(), ")"));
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
