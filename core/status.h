// Status helpers for fallible boundaries.
//
// fingersynth returns absl::Status / absl::StatusOr<T> at every boundary that can fail on input
// (files, requests, options). The codes are gRPC's, so the service maps them one to one. Messages
// name the file, line, field or frame at fault. These macros keep call sites short.
#pragma once

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

#define FS_STATUS_CONCAT_INNER_(a, b) a##b
#define FS_STATUS_CONCAT_(a, b) FS_STATUS_CONCAT_INNER_(a, b)

// Returns from the current function if `expr` (an absl::Status) is not OK.
#define FS_RETURN_IF_ERROR(expr)             \
  do {                                       \
    ::absl::Status fs_status_ = (expr);      \
    if (!fs_status_.ok()) return fs_status_; \
  } while (false)

// `FS_ASSIGN_OR_RETURN(auto x, F());` assigns the value of an absl::StatusOr or returns its error.
#define FS_ASSIGN_OR_RETURN(lhs, expr) \
  FS_ASSIGN_OR_RETURN_IMPL_(FS_STATUS_CONCAT_(fs_statusor_, __LINE__), lhs, expr)
#define FS_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                              \
  if (!tmp.ok()) return std::move(tmp).status();  \
  lhs = std::move(tmp).value()

namespace fingersynth {

// Prefixes a status message with context ("take.json: " + message); keeps the code.
inline absl::Status WithContext(const absl::Status& s, const std::string& context) {
  if (s.ok()) return s;
  return absl::Status(s.code(), absl::StrCat(context, ": ", s.message()));
}

// The same for a StatusOr: the value passes through, an error gets the context.
template <typename T>
absl::StatusOr<T> WithContext(absl::StatusOr<T> s, const std::string& context) {
  if (s.ok()) return s;
  return WithContext(s.status(), context);
}

}  // namespace fingersynth
