// The registry of kNN backends: the one table that maps a backend's name (KnnParams::backend, the
// JSON of a manifest's build.index and of the database's @index_params, the ingest inspect output)
// to its stable serialized id (the backend field of the kNN header, index/knn_index.h) and to its
// factory functions.
//
// Why: adding a backend then takes its own file pair (index/knn_<name>.{h,cc}, implementing
// index/knn_backend.h) and one line in the table in knn_registry.cc; parsing, writing, validation,
// error messages that list the known names, and the contract tests (tests/index/knn_index_test.cc
// iterates the table) follow. The manifest schema's list of names (schemas/manifest.schema.json,
// build.index.backend) is checked against the table by tests/index/knn_registry_test.cc.
// A backend that needs tunables beyond KnnParams' adds fields there (and to KnnParamsToJson /
// KnnParamsFromJson in index/database.cc) and keeps their values in its own blob: the parameter
// slots of the serialized header are version 1's and fixed.
//
// Ids: never change or reuse one; files written with it must keep reading. 0 exact, 1 kdtree,
// 2 kmeans are in version-1 files (tests/data/golden/).
//
// Thread safety: the table is constant; every function may be called from any thread, also during
// static initialization.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "index/knn_backend.h"
#include "index/knn_index.h"

namespace fingersynth {

using KnnBuildFn = absl::StatusOr<std::unique_ptr<const KnnBackend>> (*)(const KnnMatrix& data,
                                                                         const KnnParams& params);
// `params` holds the header's (version-1) parameters; a backend whose tunables live in its blob
// fills them in (KnnIndex::params() then reports them).
using KnnLoadFn = absl::StatusOr<std::unique_ptr<const KnnBackend>> (*)(std::string_view blob,
                                                                        const KnnMatrix& data,
                                                                        KnnParams* params);

struct KnnBackendInfo {
  const char* name;  // KnnParams::backend: lowercase letters, digits and '_', unique
  uint32_t id;       // serialized header id, unique and stable
  KnnBuildFn build;  // builds over a validated matrix (see knn_backend.h)
  KnnLoadFn load;    // restores from the blob of a verified header
};

// Every registered backend, in id order.
std::span<const KnnBackendInfo> KnnBackends();

// "exact, kdtree, kmeans": the registered names, for messages.
std::string KnnBackendNames();

// The backend of a name; InvalidArgument `unknown kNN backend "x" (known: exact, kdtree, kmeans)`.
absl::StatusOr<const KnnBackendInfo*> KnnBackendByName(std::string_view name);

// The backend of a serialized id; Unimplemented (a file from a build that knows more backends)
// `unknown kNN backend id 7 (this build knows 0 exact, 1 kdtree, 2 kmeans)`.
absl::StatusOr<const KnnBackendInfo*> KnnBackendById(uint32_t id);

}  // namespace fingersynth
