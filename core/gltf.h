// glTF 2.0 for clips: a take's motions as node hierarchies with one animation, and its colliders as
// animated meshes, in one binary file (GLB); and clips read back from glTF (GLB or .gltf with its
// buffers) into motions.
//
// Written (WriteGlb):
// - one node per motion (its id; extras {"fingersynth_motion": id, "unit_scale": …,
//   "frame_time": …}), whose children are the skeleton's roots; one node per joint: its rest
//   translation is the BVH offset, its rotation frame 0's, and extras {"bvh_channels": "Xposition
//   … Zrotation"} so that BVH → glTF → BVH keeps the channel layout; an End Site is a child node
//   named "<joint>_end" with extras {"bvh_end_site": true};
// - one animation named after the take: per frame (times f · frame_time, LINEAR), the rotation of
//   every joint with rotation channels and the translation of every joint with position channels;
//   the pose of every moving collider;
// - one mesh per collider (positions and 32-bit indices, a plain material), its node named after
//   the collider with extras {"class": …}.
// Metres, right-handed, as the take (glTF's +Y up is the usual BVH convention; nothing is turned).
// No skin: every viewer and DCC importer shows the node hierarchy (Blender imports it as empties).
// Values are float32, as glTF stores them: rotations round-trip within ~1e-5°, positions within
// ~1e-7 of their magnitude.
//
// Read (ReadGltf): the motions of a file: every node carrying "fingersynth_motion" with its
// subtree, else the joints of each skin, else each scene root's subtree that holds no mesh. A
// joint's channels come from its "bvh_channels" extras, else Xposition Yposition Zposition for
// roots and joints whose translation is animated, and Zrotation Yrotation Xrotation for every
// joint. The clip is sampled from the earliest key time to the latest at the file's "frame_time"
// extras, else at the smallest step between the animation's key times; LINEAR keys are interpolated
// (slerp), STEP held, CUBICSPLINE evaluated as Hermite splines. Static uniform scales of ancestors
// are folded into offsets; scale keys that stay the node's static scale are ignored (Blender keys
// every channel); other scales are refused. Errors name the file and the node, accessor or
// animation.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "core/math.h"
#include "core/mesh.h"
#include "core/motion.h"
#include "core/status.h"

namespace fingersynth {

struct Take;

struct GltfClip {
  std::string name;  // the animation's name
  struct NamedMotion {
    std::string id;
    const Motion* motion = nullptr;  // not owned
  };
  std::vector<NamedMotion> motions;  // all with the same frame count and frame time
  struct Object {
    std::string name, class_name;
    const TriangleMesh* mesh = nullptr;  // not owned; vertices in the object's frame, metres
    std::vector<Iso3> poses;             // object → world per frame, or one for a static object
    std::array<float, 4> color = {0.24f, 0.70f, 0.44f, 1.0f};  // base colour, linear RGBA
  };
  std::vector<Object> objects;
};

// The take's motions (each replaced by motions[m] where that is non-null) and colliders.
// `motions` is empty or has one entry per take motion; it and the take must outlive the clip.
GltfClip GltfClipOfTake(const Take& take, std::span<const Motion* const> motions = {});

// GLB bytes of a clip. InvalidArgument for an empty clip, frame counts or times that differ,
// non-finite values, object poses that are neither one nor one per frame.
absl::StatusOr<std::string> FormatGlb(const GltfClip& clip);
// FormatGlb written atomically to `path` (core/file_io.h); errors name the path.
absl::Status WriteGlb(const GltfClip& clip, const std::string& path);

struct GltfMotion {
  std::string id;  // the motion node's name (or the skin's, or the root's)
  Motion motion;
};

struct GltfReadOptions {
  // Largest accepted file (bytes) and sampled frame count; larger ones are refused.
  size_t max_bytes = size_t{1} << 31;
  int max_frames = 10'000'000;
  // Largest sampled motion (frames × channels; 8 bytes each): the frame count comes from key
  // times and the step, not from the file's size.
  int64_t max_channel_values = int64_t{1} << 28;
  // Sampling step (seconds) when the file gives none; 0: the smallest key step. ≥ 0.
  double frame_time = 0;
};

// `path` ends in .glb (binary) or .gltf (JSON; buffers by relative URI or data URI).
absl::StatusOr<std::vector<GltfMotion>> ReadGltf(const std::string& path,
                                                 const GltfReadOptions& options = {});
// The same from bytes in memory; `name` prefixes messages, `base_dir` resolves buffer URIs.
absl::StatusOr<std::vector<GltfMotion>> ParseGltf(std::string_view bytes, const std::string& name,
                                                  const std::string& base_dir,
                                                  const GltfReadOptions& options = {});

}  // namespace fingersynth
