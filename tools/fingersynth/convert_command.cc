// `fingersynth convert IN OUT`: clips between BVH and glTF (core/gltf.h), and a take (its motions
// and colliders) to one GLB.
//
//   convert CLIP.bvh OUT.glb [--unit-scale S]      a BVH clip as glTF
//   convert TAKE.take.json OUT.glb                  a take: every motion and the colliders
//   convert IN.glb|IN.gltf OUT.bvh [--motion ID]    one motion of a glTF file as BVH (in the unit
//                                                   the file records, else metres)
//   convert IN.glb|IN.gltf OUT_DIR/                 every motion as OUT_DIR/<id>.bvh
#include <cstdio>
#include <filesystem>

#include "core/bvh.h"
#include "core/file_io.h"
#include "core/gltf.h"
#include "core/take.h"
#include "tools/fingersynth/commands.h"

namespace fingersynth::cli {
namespace {

namespace fs = std::filesystem;

struct ConvertFlags {
  std::string in, out, motion;
  double unit_scale = 1.0;
  double frame_time = 0;
};

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

absl::Status RunConvert(const ConvertFlags& f) {
  const bool to_glb = EndsWith(f.out, ".glb");
  if (EndsWith(f.in, ".bvh")) {
    if (!to_glb) return UsageError(absl::StrCat(f.out, ": a BVH converts to .glb"));
    BvhReadOptions o;
    o.unit_scale = f.unit_scale;
    FS_ASSIGN_OR_RETURN(const Motion m, ReadBvh(f.in, o));
    GltfClip clip;
    clip.name = fs::path(f.in).stem().string();
    clip.motions.push_back({clip.name, &m});
    FS_RETURN_IF_ERROR(WriteGlb(clip, f.out));
    std::printf("wrote %s (%d joints, %d frames)\n", f.out.c_str(), m.skeleton().num_joints(),
                m.num_frames());
    return absl::OkStatus();
  }
  if (EndsWith(f.in, ".json")) {
    if (!to_glb) return UsageError(absl::StrCat(f.out, ": a take converts to .glb"));
    FS_ASSIGN_OR_RETURN(const Take take, LoadTake(f.in));
    FS_RETURN_IF_ERROR(WriteGlb(GltfClipOfTake(take), f.out));
    std::printf("wrote %s (%zu motions, %zu colliders, %d frames)\n", f.out.c_str(),
                take.motions.size(), take.colliders.size(), take.num_frames());
    return absl::OkStatus();
  }
  if (!EndsWith(f.in, ".glb") && !EndsWith(f.in, ".gltf")) {
    return UsageError(absl::StrCat(f.in, ": expected a .bvh, .glb, .gltf or take .json file"));
  }
  GltfReadOptions o;
  o.frame_time = f.frame_time;
  FS_ASSIGN_OR_RETURN(std::vector<GltfMotion> motions, ReadGltf(f.in, o));
  std::string ids;
  for (const GltfMotion& m : motions) absl::StrAppend(&ids, ids.empty() ? "" : ", ", m.id);
  if (EndsWith(f.out, ".bvh")) {
    const GltfMotion* chosen = nullptr;
    for (const GltfMotion& m : motions) {
      if (f.motion.empty() ? motions.size() == 1 : m.id == f.motion) chosen = &m;
    }
    if (chosen == nullptr) {
      return UsageError(absl::StrCat(f.in, ": ",
                                     f.motion.empty()
                                         ? "several motions, choose one with --motion: "
                                         : absl::StrCat("no motion \"", f.motion, "\"; it has: "),
                                     ids));
    }
    FS_RETURN_IF_ERROR(WriteBvh(chosen->motion, f.out));
    std::printf("wrote %s (motion %s, %d frames)\n", f.out.c_str(), chosen->id.c_str(),
                chosen->motion.num_frames());
    return absl::OkStatus();
  }
  if (to_glb) return UsageError(absl::StrCat(f.out, ": glTF to glTF is a copy"));
  std::error_code ec;
  fs::create_directories(f.out, ec);
  if (ec) return absl::InternalError(absl::StrCat(f.out, ": cannot create folder: ", ec.message()));
  for (const GltfMotion& m : motions) {
    if (!f.motion.empty() && m.id != f.motion) continue;
    FS_ASSIGN_OR_RETURN(const std::string path, FileInFolder(f.out, m.id, ".bvh", "motion"));
    FS_RETURN_IF_ERROR(WriteBvh(m.motion, path));
    std::printf("wrote %s\n", path.c_str());
  }
  return absl::OkStatus();
}

}  // namespace

void RegisterConvertCommands(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "convert", "Convert clips between BVH and glTF, or a take (motions and colliders) to GLB");
  static ConvertFlags flags;
  cmd->add_option("in", flags.in, "A .bvh clip, a take .json, or a .glb/.gltf file")->required();
  cmd->add_option("out", flags.out, "OUT.glb, OUT.bvh, or a folder for every motion as BVH")
      ->required();
  cmd->add_option("--unit-scale", flags.unit_scale, "BVH input: metres per file unit")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--motion", flags.motion, "glTF input: the motion to write (its node's name)");
  cmd->add_option("--frame-time", flags.frame_time,
                  "glTF input without fingersynth's extras: the sampling step in seconds "
                  "(default: the smallest key step)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([]() {
    const absl::Status s = RunConvert(flags);
    std::exit(s.ok() ? kExitOk : Fail(s));
  });
}

}  // namespace fingersynth::cli
