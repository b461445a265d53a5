// The service's request path below gRPC. The first byte picks the message, the rest is its wire
// bytes:
//   0: SynthesizeRequest, 1: FindHandsRequest, 2: QueryNearestSegmentsRequest.
// With FINGERSYNTH_FUZZ_DB naming a database file, the server itself handles each request
// (FingerSynthesisService over that database, loaded once at start-up, with small limits and no
// mesh cache, so that nothing carries over between inputs): its limits, the conversions and
// validation of proto/convert_rpc.h, then the engine (takes of at most kEngineMaxFrames frames),
// the search or the hand search. Without it, and for longer takes, only the server's steps before
// the engine run: the same conversions with the same limits. Either way a synthesis request's
// meshes get no distance grid (NoGrids, below).
#include <grpcpp/server_context.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "fuzz/fuzz_util.h"
#include "proto/convert.h"
#include "proto/convert_rpc.h"
#include "service/service.h"

namespace fs = fingersynth;
namespace pb = fingersynth::v1;

namespace {

// Small enough that one input runs in about a second in the instrumented build, where the
// engine is ~100 times slower than in a release build.
fs::service::ServiceOptions FuzzServiceOptions() {
  fs::service::ServiceOptions o;
  o.max_frames = 48;
  o.max_channels = 600;
  o.max_work = 48 * 2 * 3;  // frames × hands × colliders
  o.max_queries = 16;
  o.max_query_k = 32;
  o.max_query_matches = 256;
  o.max_mesh_vertices = 1000;
  o.max_mesh_faces = 2000;
  o.grid_cell_m = 0.01;      // unused: the harness asks for no grids (NoGrids)
  o.mesh_cache_entries = 0;  // no state kept between inputs
  o.mesh_cache_mib = 0;
  o.log_calls = false;
  return o;
}

fs::service::FingerSynthesisService* service = nullptr;  // null: validation only

// Takes of up to this many frames go through the server and its engine, longer ones through the
// conversions only. A take whose fingers cannot be cleared of a collider (a hand inside a mesh)
// makes step 7 try every fallback on every finger: ~56 ms a frame in a release build (30-40 times
// a normal frame), ~1.8 s here, so 4 frames stay within libFuzzer's 10 s timeout.
constexpr int kEngineMaxFrames = 4;

// The request's own collider_grid_cell_m is validated, then replaced by 0 (no distance grids): a
// grid is up to 2^19 exact distance queries per mesh, tens of seconds in this build for any large
// mesh, and the grid is built from a mesh that has passed validation already.
void NoGrids(pb::SynthesizeRequest* req) {
  fs::synth::SynthesisOptions options;
  fs::GeometryOptions geometry;
  (void)fs::proto::SynthesisOptionsFromRequest(*req, &options, &geometry);
  req->mutable_options()->set_collider_grid_cell_m(0);
}

// What FingerSynthesisService::Run does before the engine (without a database).
void ValidateSynthesize(const pb::SynthesizeRequest& req, const fs::service::ServiceOptions& o) {
  const fs::proto::TakeSize size = fs::proto::TakeSizeOfProto(req.take());
  if (size.num_frames > o.max_frames || size.channels > o.max_channels || size.work() > o.max_work)
    return;
  fs::synth::SynthesisOptions options;
  fs::GeometryOptions geometry;
  geometry.distance_grid = true;
  geometry.grid.cell_m = o.grid_cell_m;
  if (!fs::proto::SynthesisOptionsFromRequest(req, &options, &geometry).ok()) return;
  fs::proto::TakeFromProtoOptions conv;
  conv.limits.max_frames = o.max_frames;
  conv.limits.max_mesh_vertices = o.max_mesh_vertices;
  conv.limits.max_mesh_faces = o.max_mesh_faces;
  conv.build_mesh = [geometry](fs::TriangleMesh mesh) {
    return fs::MeshGeometry::Build(std::move(mesh), geometry);
  };
  absl::StatusOr<fs::Take> take = fs::proto::TakeFromProto(req.take(), conv);
  if (take.ok()) FS_FUZZ_CHECK(take->Validate().ok(), "a converted take does not validate");
  (void)fs::proto::ResponsePartsFromProto(req);
}

void ValidateFindHands(const pb::FindHandsRequest& req, const fs::service::ServiceOptions& o) {
  fs::proto::TakeLimits limits;
  limits.max_frames = o.max_frames;
  absl::StatusOr<fs::proto::FindHandsQuery> query = fs::proto::FindHandsQueryFromProto(req, limits);
  if (!query.ok()) return;
  pb::FindHandsResponse response;
  (void)fs::proto::FindHandsToProto(*query, {}, "skeleton", &response);
}

void ValidateQuery(const pb::QueryNearestSegmentsRequest& req,
                   const fs::service::ServiceOptions& o) {
  const fs::proto::SegmentQueryLimits limits{
      .max_queries = o.max_queries, .max_k = o.max_query_k, .max_frames = o.max_frames};
  absl::StatusOr<fs::proto::SegmentQuery> query = fs::proto::SegmentQueryFromProto(req, limits);
  if (!query.ok()) return;
  const fs::FeatureSpec spec;
  for (const fs::WristTrajectory& t : query->trajectories) (void)fs::RawFeature(t, spec);
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  const char* db = std::getenv("FINGERSYNTH_FUZZ_DB");
  if (db == nullptr || *db == '\0') {
    std::fprintf(stderr, "fuzz_request: FINGERSYNTH_FUZZ_DB not set: validation only\n");
    return 0;
  }
  service = new fs::service::FingerSynthesisService(FuzzServiceOptions());
  if (absl::Status s = service->Load(db); !s.ok()) {
    std::fprintf(stderr, "fuzz_request: FINGERSYNTH_FUZZ_DB=%s: %s\n", db,
                 std::string(s.message()).c_str());
    std::exit(2);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 1) return 0;
  static const fs::service::ServiceOptions options = FuzzServiceOptions();
  const uint8_t* wire = data + 1;
  const int n = static_cast<int>(size - 1);
  grpc::ServerContext context;  // no deadline, never cancelled, no metadata
  switch (data[0] % 3) {
    case 0: {
      pb::SynthesizeRequest req;
      if (!req.ParseFromArray(wire, n)) return 0;
      NoGrids(&req);
      if (service == nullptr ||
          fs::proto::TakeSizeOfProto(req.take()).num_frames > kEngineMaxFrames) {
        ValidateSynthesize(req, options);
      } else {
        pb::SynthesizeResponse response;
        (void)service->Synthesize(&context, &req, &response);
      }
      break;
    }
    case 1: {
      pb::FindHandsRequest req;
      if (!req.ParseFromArray(wire, n)) return 0;
      if (service == nullptr) {
        ValidateFindHands(req, options);
      } else {
        pb::FindHandsResponse response;
        (void)service->FindHands(&context, &req, &response);
      }
      break;
    }
    default: {
      pb::QueryNearestSegmentsRequest req;
      if (!req.ParseFromArray(wire, n)) return 0;
      if (service == nullptr) {
        ValidateQuery(req, options);
      } else {
        pb::QueryNearestSegmentsResponse response;
        (void)service->QueryNearestSegments(&context, &req, &response);
      }
      break;
    }
  }
  return 0;
}
