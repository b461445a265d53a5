// The conversions of each RPC of fingersynth.v1 (proto/fingersynth/v1/fingersynth.proto) between
// its messages and engine-side types, one section per RPC. The core types they carry (takes,
// motions, meshes, transforms, trajectories, options) are proto/convert.h's.
//
// Both directions live here so that the service only validates its limits, calls the engine and
// maps the status, and a client only calls these functions:
//   the server: request → engine (…FromProto) and engine → response (…ToProto);
//   a client:   engine → request (…ToProto) and response → engine (…FromProto).
// Doubles are copied bit for bit. Every …FromProto of a message is also its validation: errors are
// InvalidArgument naming the field path ("tracks[1].rotations: frame 7, joint 'LeftHandIndex2' is
// not a unit quaternion"); limits give ResourceExhausted. The …ToProto functions take what the
// engine produced; an inconsistency there (a hand or segment id out of range) is Internal, not the
// caller's fault.
//
// No engine: this library links core, the index's headers (DatabaseContents,
// DatabaseSearchResult: plain structs) and synth_options, never fingersynth::synth, so a client
// does not link the engine. A synthesis result therefore enters as plain inputs (the output
// motions, each hand's finger joints, the report text) that the service takes from its
// synth::SynthesisResult.
//
// Adding an RPC: its messages and rpc in the .proto, a section here (engine-side struct,
// ToProto / FromProto, tests in tests/proto/), the handler in service/service.{h,cc}, the call in
// clients/cpp/client.{h,cc} (and a subcommand in tools/fingersynth/remote_command.cc).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "core/take.h"
#include "core/take_infer.h"
#include "fingersynth/v1/fingersynth.pb.h"
#include "index/database.h"
#include "index/features.h"
#include "proto/convert.h"
#include "synth/options.h"

namespace fingersynth::proto {

// --- GetDatabaseInfo: DatabaseInfo ------------------------------------------------------------

struct HandSummary {
  Side side = Side::kRight;
  int num_joints = 0;    // finger joints, thumb → pinky, base → last
  int num_segments = 0;  // database segments of this hand
  std::array<int, kNumFingers> joints_per_finger = {};
  std::array<double, kNumFingers> chain_lengths_m = {};  // base joint to last joint (metres)
  // The rig (core/graft.h HandRig): per finger joint, thumb → pinky, base → last; empty when the
  // server did not send it.
  std::vector<Vec3> rest_offsets_m;
  bool mirrored = false;
};

// The hand rig a HandSummary describes, for grafting (an error when it carries none).
absl::StatusOr<HandRig> RigOf(const HandSummary& hand);

// What a server serves: DatabaseInfo field by field (the proto documents each).
struct ServerInfo {
  std::string name;
  std::string path;
  std::string build_id;
  int num_segments = 0;
  int num_takes = 0;
  double frame_time_s = 0;         // 0 when the database has no takes
  std::vector<HandSummary> hands;  // the hands present, left first
  std::vector<std::string> collider_classes;
  std::vector<std::string> catalog_classes;
  int feature_samples = 0;
  int feature_up_axis = 1;  // 0 = x, 1 = y, 2 = z
  int max_frames = 0;
  int64_t max_work = 0;
  int max_in_flight = 0;
  int64_t max_receive_bytes = 0;
  std::string server_version;
  std::string server_instance;
  int synthesis_in_flight = 0;  // a snapshot
};

// The database's part of ServerInfo: name (the manifest's "name", else `path`), path, build id,
// counts, the first take's frame time, per present hand its segments, joints per finger and chain
// lengths (the sum of the rest offsets of joints 1 … n−1 of each chain), the collider classes and
// the feature resampling. The server's fields (catalog classes, limits, version, instance) are
// left for the caller.
ServerInfo DescribeDatabase(const DatabaseContents& contents, const std::string& path);
void DatabaseInfoToProto(const ServerInfo& info, pb::DatabaseInfo* out);
// Checks: a build id; counts ≥ 0; a finite frame time ≥ 0 (> 0 with takes); per hand a known side
// (once), 5 joints per finger adding up to num_joints, 5 finite chain lengths ≥ 0, and segments
// that add up to at most num_segments; class names not empty; feature_samples ≥ 2; an up axis of
// 0, 1 or 2; every limit ≥ 1.
absl::StatusOr<ServerInfo> DatabaseInfoFromProto(const pb::DatabaseInfo& msg);

// --- QueryNearestSegments: request ------------------------------------------------------------

struct SegmentQueryLimits {
  int max_queries = 4096;   // trajectories per call (above: ResourceExhausted)
  int max_k = 1024;         // k in [1, max_k]
  int max_frames = 100000;  // per trajectory (above: ResourceExhausted)
};

// k nearest database segments of a batch of wrist trajectories of one hand and segment kind.
struct SegmentQuery {
  Side side = Side::kRight;
  SegmentKind kind = SegmentKind::kFree;
  // The wire's kind of an interaction query is its collider class (every class shares one index;
  // the class enters the exact cost through its variants); "" for a free query.
  std::string collider_class;
  int k = 5;
  std::vector<WristTrajectory> trajectories;  // each in its segment's reference frame
};

// kind = "free" for a free query, else the collider class (which must then not be empty).
void SegmentQueryToProto(const SegmentQuery& query, pb::QueryNearestSegmentsRequest* out);
// Everything but the trajectories, in the server's order: side, kind ("free" or a class; empty is
// InvalidArgument), k in [1, max_k], 1 … max_queries queries (more: ResourceExhausted). The
// server checks its partition next, then converts the trajectories one by one
// (QueryTrajectoryFromProto), so that none is held twice.
absl::StatusOr<SegmentQuery> SegmentQueryHeaderFromProto(const pb::QueryNearestSegmentsRequest& msg,
                                                         const SegmentQueryLimits& limits);
// Trajectory q of the request ("queries[q]", proto/convert.h's TrajectoryFromProto).
absl::StatusOr<WristTrajectory> QueryTrajectoryFromProto(const pb::QueryNearestSegmentsRequest& msg,
                                                         int q, const SegmentQueryLimits& limits);
// The header, then every trajectory.
absl::StatusOr<SegmentQuery> SegmentQueryFromProto(const pb::QueryNearestSegmentsRequest& msg,
                                                   const SegmentQueryLimits& limits);

// --- QueryNearestSegments: response -----------------------------------------------------------

struct SegmentMatch {
  int segment_id = -1;  // DatabaseContents::segments index
  double distance = 0;  // squared feature distance (the index's float, widened exactly)
  std::string take;     // the segment's source take
  int frame_begin = 0;  // its frames in that take [begin, end)
  int frame_end = 0;
};

// Database::Search's result for `num_queries` queries of `k` (row-major n × k ids and squared
// distances) → one QueryResult per query, its matches nearest first. Padding (id −1, distance
// +inf: the partition has fewer than k segments) is left out, so such a query has fewer than k
// matches, never a match with a negative id. Take and frames from `contents`. Internal for a
// result that is not n × k or an id outside contents.segments.
absl::Status SearchResultToProto(const DatabaseSearchResult& result, int num_queries, int k,
                                 const DatabaseContents& contents,
                                 pb::QueryNearestSegmentsResponse* out);
// The response to a request of `num_queries` queries with `k`: per query its matches. Checks: one
// result per query; at most k matches each; ids ≥ 0 and distinct within a result; distances finite,
// ≥ 0 and ascending; a take name; 0 ≤ frame_begin < frame_end.
absl::StatusOr<std::vector<std::vector<SegmentMatch>>> SearchResultFromProto(
    const pb::QueryNearestSegmentsResponse& msg, int num_queries, int k);
// Back to Database::Search's layout: n × k, each row padded with id −1 / distance +inf.
DatabaseSearchResult PaddedSearchResult(const std::vector<std::vector<SegmentMatch>>& matches,
                                        int k);

// --- Synthesize / SynthesizeStream: request ---------------------------------------------------

// Which parts of SynthesizeResponse a request asks for (SynthesizeRequest's skip_tracks,
// skip_channels, return_bvh).
struct ResponseParts {
  bool tracks = true;    // FingerTrack rotations
  bool channels = true;  // OutputMotion channels
  bool bvh = false;      // OutputMotion BVH text
};

// The take (every motion, hand map and collider, meshes inline), the options that differ from
// `base` (all of them when base is null; with the engine's defaults as base, a request without
// changes carries no options message, so the server keeps its shared engine) and the parts.
void SynthesizeRequestToProto(const Take& take, const synth::SynthesisOptions& options,
                              const synth::SynthesisOptions* base, const ResponseParts& parts,
                              pb::SynthesizeRequest* out);
ResponseParts ResponsePartsFromProto(const pb::SynthesizeRequest& msg);

// The request's size, read from the wire before anything is converted (the server's cheap limits).
struct TakeSize {
  int num_frames = 0;    // the longest motion's frames
  int64_t channels = 0;  // channel values per frame over the motions and the collider tracks
  int hands = 0;
  int colliders = 0;
  // frames × hands × colliders, a take without hands or colliders counting 1 of each; the largest
  // int64 when the product does not fit.
  int64_t work() const;
};
TakeSize TakeSizeOfProto(const pb::Take& msg);

// The request's options on top of *options (SynthesisOptionsFromProto: InvalidArgument naming
// "options.<field>"), and the geometry its inline meshes are built with: *geometry (the server's)
// unless the request sets collider_grid_cell_m (a distance grid at that cell; none for 0).
absl::Status SynthesisOptionsFromRequest(const pb::SynthesizeRequest& msg,
                                         synth::SynthesisOptions* options,
                                         GeometryOptions* geometry);

// --- Synthesize / SynthesizeStream: response --------------------------------------------------

// One synthesized hand (synth::HandSynthesis): its Take::hands index and its finger joints
// (indices into the skeleton of that hand's motion; thumb → pinky, base → last).
struct SynthesizedHand {
  int take_hand = 0;
  std::vector<int> joints;
};

// The response of a synthesis of `take`: per hand (unless !parts.tracks) a FingerTrack of the
// output motion's local rotations of its joints at every frame; per take motion an OutputMotion
// with its channels (unless !parts.channels) and BVH text (when parts.bvh); the report. `motions`:
// the output, one per take motion (Take::motions order). Internal when the motions or hands do not
// fit the take.
absl::Status SynthesizeResponseToProto(const Take& take, const std::vector<Motion>& motions,
                                       const std::vector<SynthesizedHand>& hands,
                                       std::string report_json, const ResponseParts& parts,
                                       pb::SynthesizeResponse* out);

// A FingerTrack as the client reads it.
struct HandTrack {
  Side side = Side::kRight;
  int motion = 0;                   // Take::motions index (FingerTrack.motion is its id)
  std::vector<std::string> joints;  // FingerTrack.joints
  std::vector<int> joint_indices;   // the same in the motion's skeleton
  int num_frames = 0;
  std::vector<Quat> rotations;  // num_frames × joints, local (w x y z as sent)
};

// What a synthesis returned, in core types.
struct SynthesisOutput {
  std::vector<Motion> motions;   // Take::motions order: the take's motions with the output channels
  std::vector<std::string> bvh;  // per take motion: its BVH text when asked, else ""
  std::vector<HandTrack> tracks;  // in response order
  std::string report_json;
};

// The take's motions with the response's channels written (every other property, such as the
// source unit scale, the take's), and their BVH texts. Checks: each OutputMotion names a motion of
// the take, once; with parts.channels every take motion has one; channels, when present, are
// exactly frames × channels finite values (the error names frame, channel and joint); with
// parts.bvh each has its BVH text.
absl::Status OutputMotionsFromProto(const pb::SynthesizeResponse& msg, const Take& take,
                                    const ResponseParts& parts, std::vector<Motion>* motions,
                                    std::vector<std::string>* bvh);
// The finger tracks. Checks: with parts.tracks one per take hand; each of a known side whose hand
// lives in the named motion (one track per hand); joint names of that skeleton; the motion's frame
// count; frames × joints × 4 finite values, each quaternion of unit norm (within 1e-6).
absl::StatusOr<std::vector<HandTrack>> HandTracksFromProto(const pb::SynthesizeResponse& msg,
                                                           const Take& take,
                                                           const ResponseParts& parts);
// All of it; report_json must be a JSON text.
absl::StatusOr<SynthesisOutput> SynthesizeResponseFromProto(const pb::SynthesizeResponse& msg,
                                                            const Take& take,
                                                            const ResponseParts& parts);

// --- SynthesizeStream: progress and result chunks ---------------------------------------------

struct StreamProgress {
  std::string stage;    // "segment", "search", "correct", …, "done"
  double fraction = 0;  // 0 … 1 over the whole request
};
void ProgressToProto(std::string_view stage, double fraction, pb::SynthesizeStreamMessage* out);
// A stage name; a finite fraction in [0, 1].
absl::StatusOr<StreamProgress> ProgressFromProto(const pb::Progress& msg);

// ---- FindHands ----------------------------------------------------------------------------------

struct FindHandsQuery {
  Skeleton skeleton;              // metres
  std::optional<Side> hand_side;  // a one-hand rig whose names carry no side
  bool graft = false;
  GraftOptions graft_options;                       // hand_length_m only
  std::array<std::optional<Vec3>, 2> palm_normals;  // [left, right], unit
};
void FindHandsQueryToProto(const FindHandsQuery& query, pb::FindHandsRequest* out);
// The skeleton (SkeletonFromProto with `limits`), the side, a hand length finite and > 0, palm
// normals finite and non-zero.
absl::StatusOr<FindHandsQuery> FindHandsQueryFromProto(const pb::FindHandsRequest& msg,
                                                       const TakeLimits& limits);
// Answers the query (core/take_infer.h PlanHands, then GraftPlannedHands on the rest pose with
// `rigs` by geometric side, core/graft.h PutGraftRig): no engine, so a client with a database
// file answers it itself (`fingersynth hands --db`). Without `query.graft`, wrists without fingers
// are an error (Unimplemented, naming the wrist); a wrist whose side has no rig is
// FailedPrecondition. `source` names the skeleton in errors.
absl::Status FindHandsToProto(const FindHandsQuery& query,
                              const std::array<std::optional<HandRig>, 2>& rigs,
                              const std::string& source, pb::FindHandsResponse* out);

// The serialized response in chunks of `chunk_bytes` (≥ 1): ResultChunkCount chunks (≥ 1, an empty
// response is one empty chunk); chunk `index` is bytes [index × chunk_bytes, +chunk_bytes).
int ResultChunkCount(size_t data_bytes, size_t chunk_bytes);
void ResultChunkToProto(const std::string& data, size_t chunk_bytes, int index,
                        pb::SynthesizeStreamMessage* out);

// Reassembles the chunks of a stream. DataLoss (the transport lost or reordered data): a chunk out
// of order, a count that changes or is < 1, fewer chunks than announced, bytes that do not parse.
class ResultAssembler {
 public:
  absl::Status Add(const pb::ResultChunk& chunk);
  absl::Status Finish(pb::SynthesizeResponse* out) const;

 private:
  std::string data_;
  int expected_ = -1;
  int next_ = 0;
};

}  // namespace fingersynth::proto
