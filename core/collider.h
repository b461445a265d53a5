// Colliders: the geometry a hand can touch, with its class and where it is at every frame.
//
// A collider has a class ("cup", "head", "table", …: what the database's corrected variants are
// indexed by), a shape (shared, immutable ColliderGeometry in the shape's own frame: a mesh, or an
// analytic sphere, capsule or half-space, core/analytic_geometry.h) and a pose source:
// - static:  world = offset;
// - joint:   world = world(joint of one of the take's motions) · offset   (a head, the torso, the
//            other hand);
// - track:   world = root transform of a root-only BVH at the frame · offset   (ManipNet's object
//            tracks).
// Meshes are loaded through a MeshCache so that takes sharing a mesh share one search tree; the
// cache is thread-safe.
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>

#include "core/collider_geometry.h"
#include "core/geometry.h"
#include "core/motion.h"

namespace fingersynth {

struct ColliderPoseSource {
  enum class Kind { kStatic, kJoint, kTrack };
  Kind kind = Kind::kStatic;
  Iso3 offset = Iso3::Identity();  // mesh frame → static world / joint frame / track frame, metres
  int motion = -1;                 // kJoint: index into Take::motions
  int joint = -1;                  // kJoint: joint index in that motion's skeleton
  std::string joint_name;          // kJoint: for messages and serialisation
  std::shared_ptr<const Motion> track;  // kTrack: a root-only motion, same frame count as the take
  std::string track_path;               // kTrack: where it came from
};

struct Collider {
  std::string name;        // unique within a take
  std::string class_name;  // collider class
  std::string mesh_path;   // where the mesh came from ("" for generated meshes and shapes)
  std::shared_ptr<const ColliderGeometry> geometry;
  ColliderPoseSource pose;
};

// Thread-safe cache of loaded meshes keyed by (path, unit scale, distance-grid settings).
class MeshCache {
 public:
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> Get(const std::string& path,
                                                          const MeshLoadOptions& options,
                                                          const GeometryOptions& geometry = {});
  size_t size() const;

 private:
  mutable std::mutex mu_;
  using Key = std::tuple<std::string, double, bool, double, double, int>;
  std::map<Key, std::shared_ptr<const MeshGeometry>> meshes_;
};

}  // namespace fingersynth
