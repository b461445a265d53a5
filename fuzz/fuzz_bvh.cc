// BVH text → ParseBvh (core/bvh.h), then what the tools do with a clip they read: the hands found
// in its skeleton (presets, then the structural rule) and resolved against the motion, and the
// writer's text read back, which must reproduce the clip exactly (core/bvh.h promises it for
// unit_scale 1).
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>

#include "core/bvh.h"
#include "core/hand_map.h"
#include "core/take.h"
#include "fuzz/fuzz_util.h"

namespace fs = fingersynth;

namespace {

fs::BvhReadOptions Limits() {
  fs::BvhReadOptions o;
  o.max_frames = 2000;
  o.max_joints = 256;
  o.max_file_bytes = 1 << 20;
  return o;
}

bool SameJoint(const fs::Joint& a, const fs::Joint& b) {
  return a.name == b.name && a.parent == b.parent && a.offset == b.offset &&
         a.channels == b.channels && a.first_channel == b.first_channel &&
         a.end_site.has_value() == b.end_site.has_value() &&
         (!a.end_site || *a.end_site == *b.end_site);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::BvhReadOptions limits = Limits();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<fs::Motion> motion = fs::ParseBvh(text, "fuzz.bvh", limits);
  if (!motion.ok()) {
    FS_FUZZ_CHECK(!motion.status().message().empty(), "an error without a message");
    return 0;
  }

  // Hands, as `fingersynth inspect` and `synthesize --bvh` look for them.
  absl::StatusOr<std::vector<fs::HandMap>> maps = fs::DetectHandMaps(motion->skeleton());
  if (maps.ok()) {
    for (const fs::HandMap& map : *maps) {
      (void)fs::ResolveTakeHand(map, *motion);
      (void)fs::HandMapToJson(map);  // `fingersynth inspect --report` writes the maps it found
    }
  }
  (void)fs::FindHandsByStructure(motion->skeleton());

  // The writer's text reads back to the same clip.
  const std::string written = fs::FormatBvh(*motion);
  absl::StatusOr<fs::Motion> again = fs::ParseBvh(written, "fuzz.bvh (written back)", limits);
  FS_FUZZ_CHECK(again.ok(), "FormatBvh's text does not read back: %s",
                std::string(again.status().message()).c_str());
  const fs::Skeleton& a = motion->skeleton();
  const fs::Skeleton& b = again->skeleton();
  FS_FUZZ_CHECK(a.num_joints() == b.num_joints(), "%d joints written back as %d", a.num_joints(),
                b.num_joints());
  for (int j = 0; j < a.num_joints(); ++j) {
    FS_FUZZ_CHECK(SameJoint(a.joint(j), b.joint(j)), "joint %d ('%s') differs after the round trip",
                  j, a.joint(j).name.c_str());
  }
  FS_FUZZ_CHECK(motion->frame_time() == again->frame_time(), "frame time %.17g read back as %.17g",
                motion->frame_time(), again->frame_time());
  FS_FUZZ_CHECK(motion->channels().rows() == again->channels().rows() &&
                    motion->channels().cols() == again->channels().cols(),
                "channel matrix shape differs after the round trip");
  FS_FUZZ_CHECK(motion->channels() == again->channels(),
                "channel values differ after the round trip");
  return 0;
}
