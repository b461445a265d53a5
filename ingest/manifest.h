// The database manifest (schemas/manifest.schema.json): the takes of a capture database, the
// collider-class catalog (class → canonical mesh) and the build parameters of fingersynth-ingest.
//
//   {
//     "name": "manipnet",
//     "takes": [{"file": "cup1.take.json"}, {"file": "mug1.take.json", "split": "eval"},
//               {"take": { ...an inline take (schemas/take.schema.json)... }}],
//     "classes": {"cup": {"mesh": "meshes/cup1.obj", "unit_scale": 0.1}, ...},
//     "build": {"splits": ["train", "eval"],
//               "segmentation": {...}, "correction": {...}, "hand_model": {...},
//               "features": {...}, "index": {...}}
//   }
//
// Relative paths resolve against the manifest's folder (inline takes too). Every build parameter is
// optional; BuildParams holds the defaults and documents them. Unknown members are errors naming
// the member, so a misspelt option never silently falls back to its default.
#pragma once

#include <string>
#include <vector>

#include "core/contact.h"
#include "core/correction.h"
#include "core/geometry.h"
#include "core/hand_model.h"
#include "core/json_util.h"
#include "core/segmentation.h"
#include "core/status.h"
#include "core/take.h"
#include "index/features.h"
#include "index/knn_index.h"

namespace fingersynth::ingest {

struct BuildParams {
  // Which manifest splits go into the database ("train", "eval"); default both.
  std::vector<std::string> splits = {"train", "eval"};
  SegmentationOptions segmentation;
  CorrectionOptions correction;
  HandModelOptions hand_model;
  FeatureSpec features;
  KnnParams knn;
  // Corrected variants are computed at every variant_stride-th frame of an interaction segment and
  // the rotations in between are interpolated (slerp) from the two neighbouring corrected frames;
  // 1 = every frame (exact). ≥ 1.
  int variant_stride = 1;
  // The canonical meshes the variants are corrected against get a signed-distance grid (exact near
  // contact, see GeometryOptions); distance_grid = false corrects with the exact tree alone.
  GeometryOptions canonical_geometry = {true, {}};
  // The contact sensors stored per frame (core/contact.h; /hands/<side>/contact_sensors).
  ContactSensorOptions contact_sensors;

  absl::Status Validate() const;
  // Effective parameters (all defaults filled in) as JSON, as stored in the database.
  std::string ToJson() const;
};

// Reads build parameters from the manifest's "build" object (`context` names it in errors).
absl::StatusOr<BuildParams> ParseBuildParams(const nlohmann::json& build,
                                             const std::string& context);

struct ManifestTake {
  std::string file;         // resolved take JSON path ("" for an inline take)
  std::string inline_json;  // the inline take's JSON text ("" for a file)
  std::string name;         // for messages: the file or "takes[i]"
  std::string split = "train";
};

struct ManifestClass {
  std::string name;
  std::string mesh;  // resolved path
  std::string mesh_as_written;
  double unit_scale = 1.0;
};

struct Manifest {
  std::string path;
  std::string base_dir;
  std::string text;  // the manifest's bytes (hashed into the database)
  std::string name;
  std::vector<ManifestTake> takes;
  std::vector<ManifestClass> classes;  // sorted by name
  BuildParams build;
  int FindClass(const std::string& name) const;  // -1 when absent
};

absl::StatusOr<Manifest> LoadManifest(const std::string& path);
// Loads one of the manifest's takes (a file or an inline take).
absl::StatusOr<Take> LoadManifestTake(const Manifest& manifest, const ManifestTake& take,
                                      const TakeLoadOptions& options = {});
absl::StatusOr<Manifest> ParseManifest(std::string_view text, const std::string& path);

}  // namespace fingersynth::ingest
