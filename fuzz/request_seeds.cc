// fuzz_request_seeds OUT_DIR TAKE.take.json...: seeds for fuzz_request (scripts/fuzz.sh), each a
// selector byte and a serialized request, from real takes cut to what the fuzz target's limits (48
// frames, frames × hands × colliders ≤ 288) accept: 32 frames (4 for the engine's seeds), at most
// 3 colliders (the tracked objects first):
//   <take>_synthesize, <take>_synthesize_engine (4 frames), <take>_synthesize_options (4 frames, a
//   method and options set), <take>_find_hands, <take>_find_hands_graft, <take>_query_free,
//   <take>_query_interaction.
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>

#include "core/take.h"
#include "index/features.h"
#include "proto/convert.h"
#include "proto/convert_rpc.h"

namespace fs = fingersynth;
namespace pb = fingersynth::v1;

namespace {

constexpr int kMaxColliders = 3;

// The take's `frames` frames around its middle (its motions and collider tracks sliced alike) and
// colliders (tracked, then static, then on a joint).
fs::Take Window(const fs::Take& take, int frames) {
  const int n = take.num_frames();
  const int begin = std::max(0, n / 2 - frames / 2);
  const int end = std::min(n, begin + frames);
  fs::Take out = take;
  for (fs::TakeMotion& m : out.motions) {
    m.motion = std::make_shared<fs::Motion>(m.motion->Slice(begin, end));
  }
  for (fs::Collider& c : out.colliders) {
    if (c.pose.track) c.pose.track = std::make_shared<fs::Motion>(c.pose.track->Slice(begin, end));
  }
  using Kind = fs::ColliderPoseSource::Kind;
  std::stable_sort(
      out.colliders.begin(), out.colliders.end(), [](const fs::Collider& a, const fs::Collider& b) {
        auto rank = [](Kind k) { return k == Kind::kTrack ? 0 : k == Kind::kStatic ? 1 : 2; };
        return rank(a.pose.kind) < rank(b.pose.kind);
      });
  if (out.colliders.size() > kMaxColliders) out.colliders.resize(kMaxColliders);
  return out;
}

bool Write(const std::string& path, char selector, const google::protobuf::Message& msg) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.put(selector);
  const std::string bytes = msg.SerializeAsString();
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return static_cast<bool>(f);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s OUT_DIR TAKE.take.json...\n", argv[0]);
    return 2;
  }
  const std::string out = argv[1];
  int written = 0;
  for (int a = 2; a < argc; ++a) {
    absl::StatusOr<fs::Take> loaded = fs::LoadTake(argv[a]);
    if (!loaded.ok()) {
      std::fprintf(stderr, "%s\n", std::string(loaded.status().message()).c_str());
      return 1;
    }
    const fs::Take take = Window(*loaded, 32);
    const std::string stem = out + "/" + take.name;
    bool ok = true;

    pb::SynthesizeRequest synth;
    const fs::synth::SynthesisOptions defaults;
    fs::proto::SynthesizeRequestToProto(take, defaults, &defaults, {}, &synth);
    ok = ok && Write(stem + "_synthesize", 0, synth);
    // Short enough for the fuzz target's engine (kEngineMaxFrames), with and without options.
    const fs::Take engine_take = Window(*loaded, 4);
    fs::proto::SynthesizeRequestToProto(engine_take, defaults, &defaults, {}, &synth);
    ok = ok && Write(stem + "_synthesize_engine", 0, synth);
    fs::synth::SynthesisOptions options = defaults;
    options.smooth = false;
    options.collider_grid_cell_m = 0.02;
    fs::proto::SynthesizeRequestToProto(engine_take, options, &defaults,
                                        {.tracks = true, .channels = false, .bvh = true}, &synth);
    synth.mutable_options()->set_method("nearest");
    ok = ok && Write(stem + "_synthesize_options", 0, synth);

    fs::proto::FindHandsQuery hands;
    hands.skeleton = take.motions.front().motion->skeleton();
    pb::FindHandsRequest find;
    fs::proto::FindHandsQueryToProto(hands, &find);
    ok = ok && Write(stem + "_find_hands", 1, find);
    hands.graft = true;
    fs::proto::FindHandsQueryToProto(hands, &find);
    ok = ok && Write(stem + "_find_hands_graft", 1, find);

    if (!take.hands.empty()) {
      const int frames = take.num_frames();
      for (int interaction = 0; interaction < 2; ++interaction) {
        const int collider = interaction ? 0 : -1;  // the first: tracked when there is one
        if (interaction && take.colliders.empty()) continue;
        fs::proto::SegmentQuery query;
        query.side = take.hands.front().side;
        query.kind = interaction ? fs::SegmentKind::kInteraction : fs::SegmentKind::kFree;
        if (interaction) query.collider_class = take.colliders[collider].class_name;
        query.k = 5;
        query.trajectories.push_back(fs::SegmentWristTrajectory(take, 0, collider, 0, frames, 1));
        pb::QueryNearestSegmentsRequest req;
        fs::proto::SegmentQueryToProto(query, &req);
        ok = ok && Write(stem + (interaction ? "_query_interaction" : "_query_free"), 2, req);
      }
    }
    if (!ok) {
      std::fprintf(stderr, "cannot write the seeds of %s in %s\n", argv[a], out.c_str());
      return 1;
    }
    written += 1;
  }
  std::printf("fuzz_request_seeds: seeds of %d takes in %s\n", written, out.c_str());
  return 0;
}
