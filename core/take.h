// A take: one capture (or one synthesis input). One or more motion files, a hand map per
// hand, colliders.
//
// Described by a JSON file (schemas/take.schema.json); relative paths are relative to that
// file's folder:
//   {
//     "name": "cup1",
//     "unit_scale": 0.1,                     // default metres per file unit for every file below
//     "motions": [{"id": "left", "file": "cup1/leftHand.bvh"},
//                 {"id": "right", "file": "cup1/rightHand.bvh"},
//                 {"id": "body", "file": "cup1/body.bvh"}],
//     "hands": [{"side": "left", "motion": "left"},            // hand map detected from the preset
//               {"side": "right", "motion": "right", "hand_map": "rig/right_hand.json"}],
//     "colliders": [{"name": "cup", "class": "cup", "mesh": "meshes/cup1.obj",
//                    "pose": {"type": "track", "file": "cup1/cup1.bvh"}},
//                   {"name": "head", "class": "head", "mesh": "head.obj", "unit_scale": 1.0,
//                    "pose": {"type": "joint", "motion": "body", "joint": "Head",
//                             "translation": [0, 0.09, 0.02], "rotation_wxyz": [1, 0, 0, 0]}},
//                   {"name": "ball", "class": "ball", "shape": {"type": "sphere", "radius": 0.04},
//                    "pose": {"type": "static", "translation": [0.3, 1.0, 0.2]}}]
//   }
// A collider has either a mesh file or an analytic shape (core/analytic_geometry.h, sizes in
// metres): {"type": "sphere", "radius": R} or {"type": "capsule", "radius": R, "length": L} (axis
// along the shape frame's z). The half-space is not offered here: it is unbounded, and segment
// reference frames (index/features.cc) are placed at the centre of a collider's bounds.
// Every motion and track must have the same frame count and frame time. Static/offset transforms
// are in metres. Errors name the file and the field:
//   "cup1.take.json: colliders[0].pose.file: ..."
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/bvh.h"
#include "core/collider.h"
#include "core/file_io.h"
#include "core/hand_map.h"
#include "core/motion.h"

namespace fingersynth {

struct TakeMotion {
  std::string id;
  std::string path;
  double unit_scale = 1.0;
  std::shared_ptr<Motion> motion;
};

struct TakeHand {
  Side side = Side::kRight;
  int motion = 0;  // index into Take::motions
  HandMap map;
  ResolvedHand resolved;
};

struct Take {
  std::string name;
  std::string source;  // the JSON file, for messages
  std::vector<TakeMotion> motions;
  std::vector<TakeHand> hands;
  std::vector<Collider> colliders;

  int num_frames() const { return motions.empty() ? 0 : motions.front().motion->num_frames(); }
  double frame_time() const { return motions.empty() ? 0 : motions.front().motion->frame_time(); }
  const Motion& motion_of(const TakeHand& h) const { return *motions[h.motion].motion; }
  // World pose of collider c at a frame.
  Iso3 ColliderPose(int c, int frame) const;
  // Checks frame counts and times agree, hands and colliders refer to existing motions and joints.
  absl::Status Validate() const;
};

// Resolves a hand map against a motion's skeleton and, where the map leaves `mirrored` unset,
// decides it from how the motion's fingers curl (core/graft.h MirroredByCurl; no evidence: false).
absl::StatusOr<ResolvedHand> ResolveTakeHand(const HandMap& map, const Motion& motion);

struct TakeLoadOptions {
  // Shared mesh cache (optional; one per process is typical). When null, meshes are loaded per
  // take.
  MeshCache* mesh_cache = nullptr;
  BvhReadOptions bvh;    // limits; its unit_scale is overridden by the take's declarations
  MeshLoadOptions mesh;  // likewise
  // Search structures of the collider meshes; a distance grid makes the many capsule queries of
  // synthesis cheap (core/geometry.h). Default: exact tree only.
  GeometryOptions geometry;
};

absl::StatusOr<Take> LoadTake(const std::string& path, const TakeLoadOptions& options = {});
// Parses take JSON; relative paths resolve against base_dir.
absl::StatusOr<Take> ParseTake(std::string_view json_text, const std::string& name,
                               const std::string& base_dir, const TakeLoadOptions& options = {});

}  // namespace fingersynth
