// The JSON inputs: the first byte picks the reader, the rest is the text.
//   0: a take (core/take.h ParseTake),
//   1: a hand map (core/hand_map.h ParseHandMapJson),
//   2: a database manifest (ingest/manifest.h ParseManifest), then its takes (LoadManifestTake).
// Takes name motion, mesh and hand-map files: relative names resolve against the folder in
// FINGERSYNTH_FUZZ_JSON_FILES (scripts/fuzz.sh puts a few small real files there, which its seeds
// name, so that a take gets as far as its hands and colliders), else against an empty per-process
// folder (they are then missing at once); the size limits keep any absolute name that exists small
// to read.
#include <sys/stat.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "core/hand_map.h"
#include "core/take.h"
#include "fuzz/fuzz_util.h"
#include "ingest/manifest.h"

namespace fs = fingersynth;

namespace {

// The empty folder takes resolve their files against, removed at exit.
class EmptyDir {
 public:
  EmptyDir()
      : path_(fs::fuzz::ScratchDir() + "/fingersynth_fuzz_json_" + std::to_string(getpid())) {
    mkdir(path_.c_str(), 0700);
  }
  ~EmptyDir() { rmdir(path_.c_str()); }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

fs::TakeLoadOptions Limits() {
  fs::TakeLoadOptions o;
  o.bvh.max_frames = 2000;
  o.bvh.max_joints = 256;
  o.bvh.max_file_bytes = 64 << 10;
  o.mesh.max_vertices = 5000;
  o.mesh.max_faces = 10000;
  o.mesh.max_file_bytes = 64 << 10;
  return o;  // no mesh cache: nothing is kept between inputs
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const EmptyDir empty;
  static const std::string base = [] {
    const char* files = std::getenv("FINGERSYNTH_FUZZ_JSON_FILES");
    return files != nullptr && *files != '\0' ? std::string(files) : empty.path();
  }();
  const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
  const fs::TakeLoadOptions limits = Limits();
  switch (data[0] % 3) {
    case 0: {
      absl::StatusOr<fs::Take> take = fs::ParseTake(text, "fuzz.take.json", base, limits);
      if (take.ok()) FS_FUZZ_CHECK(take->Validate().ok(), "a parsed take does not validate");
      break;
    }
    case 1: {
      absl::StatusOr<fs::HandMap> map = fs::ParseHandMapJson(text, "fuzz.hand_map.json");
      if (map.ok()) {
        // What the writer makes of it reads back.
        absl::StatusOr<fs::HandMap> again =
            fs::ParseHandMapJson(fs::HandMapToJson(*map), "fuzz.hand_map.json (written back)");
        FS_FUZZ_CHECK(again.ok(), "HandMapToJson's text does not read back: %s",
                      std::string(again.status().message()).c_str());
      }
      break;
    }
    default: {
      absl::StatusOr<fs::ingest::Manifest> manifest =
          fs::ingest::ParseManifest(text, base + "/fuzz.manifest.json");
      if (!manifest.ok()) break;
      (void)manifest->build.Validate();
      (void)manifest->build.ToJson();
      for (size_t i = 0; i < manifest->takes.size() && i < 4; ++i) {
        (void)fs::ingest::LoadManifestTake(*manifest, manifest->takes[i], limits);
      }
      break;
    }
  }
  return 0;
}
