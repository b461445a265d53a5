// The gRPC service: a thin, strict adapter over the synthesis engine (synth/) and the database's
// index (index/). Each handler checks the server's limits, converts the request
// (proto/convert_rpc.h, which validates it and names the field and frame) before any work, calls
// the engine, converts its result into the response and maps the status; the database, its engine
// and the meshes of previous requests are shared read-only by all handler threads.
//
// Status codes: INVALID_ARGUMENT (malformed input), FAILED_PRECONDITION (a rig or class the
// database cannot serve), RESOURCE_EXHAUSTED (over max_frames, the per-request work budget or the
// in-flight limit), UNAVAILABLE (before the database is loaded, and while draining),
// DEADLINE_EXCEEDED / CANCELLED (checked between stages and inside step 7's loops).
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "fingersynth/v1/fingersynth.grpc.pb.h"
#include "proto/convert_rpc.h"
#include "synth/synthesize.h"
#include "synth/workspace.h"

namespace fingersynth::service {

struct ServiceOptions {
  int max_frames = 100000;  // per motion of a request (≈ 14 min at 120 fps)
  // Channel values per frame summed over a request's motions and tracks; with max_frames it sets
  // the receive limit (ReceiveLimitBytes).
  int max_channels = 600;
  // Per-request work budget: frames × hands × colliders (a take with no colliders counts 1).
  int64_t max_work = 2000000;
  // Longest a synthesis call may run (seconds, from its admission; 0: no limit), whatever its own
  // deadline: a bound the work budget cannot give, since the cost of a frame depends on the pose
  // (a hand inside a collider costs ~50 times a free one in the correction). The longest take the
  // other limits admit (max_frames, ~14 min at 120 fps) runs in under a minute at the 17 to 100
  // times real time measured on the shared takes.
  double max_call_s = 300;
  int max_in_flight = 16;  // concurrent Synthesize/SynthesizeStream calls
  int max_queries = 4096;  // trajectories per QueryNearestSegments call
  int max_query_k = 1024;
  int max_mesh_vertices = 1000000;  // per inline mesh
  int max_mesh_faces = 2000000;
  double grid_cell_m = 0.002;   // distance-grid cell of the colliders (as `fingersynth synthesize`)
  int mesh_cache_entries = 32;  // meshes kept between requests (by content)
  // …and at most this much memory (MeshGeometry::ApproxBytes); a larger mesh is not kept.
  int64_t mesh_cache_mib = 1024;
  // Concurrent QueryNearestSegments calls (their own pool, apart from synthesis), and the
  // matches one call may ask for (queries × k; each is ~40 bytes of response).
  int max_queries_in_flight = 32;
  int64_t max_query_matches = 262144;
  size_t stream_chunk_bytes = 1 << 20;  // SynthesizeStream result chunk size
  std::string catalog_root;  // folder the database's class meshes are named relative to ("" = none)
  // A collider class the database has no variants for: corrected at query time (what a user with
  // a new object gets, synth/ unseen classes), or refused with FAILED_PRECONDITION.
  bool refuse_unknown_classes = false;
  // With a token, every FingerSynthesis call must carry "authorization: Bearer <token>"
  // (service/security.h); else UNAUTHENTICATED.
  std::optional<std::string> token;
  // GetDatabaseInfo's path: the database file's name only unless true (then its full path).
  bool expose_host_details = false;
  // One line per call on stderr (method, frames, status, milliseconds); the fuzz target of the
  // request path (fuzz/fuzz_request.cc) turns it off.
  bool log_calls = true;
  absl::Status Validate() const;
  // What the largest allowed request needs: max_frames × max_channels doubles (8 bytes + framing)
  // plus the largest inline meshes, plus 16 MiB; clamped to gRPC's int limit.
  int ReceiveLimitBytes() const;
};

// A bounded cache of mesh geometries by content (vertices and faces), so that the meshes of a
// studio's props are built (tree + distance grid) once for all requests.
class MeshContentCache {
 public:
  MeshContentCache(int capacity, int64_t max_bytes) : capacity_(capacity), max_bytes_(max_bytes) {}
  absl::StatusOr<std::shared_ptr<const MeshGeometry>> Get(TriangleMesh mesh,
                                                          const GeometryOptions& geometry);
  size_t size() const;
  int64_t bytes() const;

 private:
  mutable std::mutex mu_;
  int capacity_;
  int64_t max_bytes_;
  int64_t bytes_ = 0;
  std::list<std::string> order_;  // most recent first
  std::map<std::string,
           std::pair<std::shared_ptr<const MeshGeometry>, std::list<std::string>::iterator>>
      meshes_;
};

class FingerSynthesisService final : public ::fingersynth::v1::FingerSynthesis::Service {
 public:
  using Clock = std::chrono::steady_clock;
  explicit FingerSynthesisService(ServiceOptions options);

  // Loads and verifies the database and creates the engine; until then every call is UNAVAILABLE.
  absl::Status Load(const std::string& db_path);
  bool ready() const { return ready_.load(); }
  // While draining, new calls are UNAVAILABLE (in-flight ones finish).
  void StartDraining() { draining_.store(true); }
  // Synthesis calls inside their handler now, and when the last one left it (steady clock; the
  // clock's epoch before any).
  int synthesis_in_flight() const { return in_flight_.load(); }
  Clock::time_point last_synthesis_end() const {
    return Clock::time_point(Clock::duration(last_end_.load()));
  }
  // Calls of every kind inside their handler (synthesis, queries, FindHands), and when the last
  // one left it: the server returns freed memory to the kernel once it has been idle a while.
  int calls_in_flight() const { return in_flight_.load() + queries_in_flight_.load(); }
  Clock::time_point last_call_end() const {
    return Clock::time_point(Clock::duration(std::max(last_end_.load(), last_query_end_.load())));
  }
  std::string instance;  // reported in DatabaseInfo.server_instance (host:port, pid)

  grpc::Status GetDatabaseInfo(grpc::ServerContext* context,
                               const v1::GetDatabaseInfoRequest* request,
                               v1::DatabaseInfo* response) override;
  grpc::Status QueryNearestSegments(grpc::ServerContext* context,
                                    const v1::QueryNearestSegmentsRequest* request,
                                    v1::QueryNearestSegmentsResponse* response) override;
  grpc::Status Synthesize(grpc::ServerContext* context, const v1::SynthesizeRequest* request,
                          v1::SynthesizeResponse* response) override;
  grpc::Status SynthesizeStream(grpc::ServerContext* context, const v1::SynthesizeRequest* request,
                                grpc::ServerWriter<v1::SynthesizeStreamMessage>* writer) override;
  grpc::Status FindHands(grpc::ServerContext* context, const v1::FindHandsRequest* request,
                         v1::FindHandsResponse* response) override;

 private:
  // What the log line of a synthesis call reports besides method, status and total time.
  struct CallStats {
    int frames = 0;
    double convert_ms = 0, engine_ms = 0, response_ms = 0;
  };
  grpc::Status Available() const;
  // UNAUTHENTICATED without the token (when the server has one).
  grpc::Status Authorize(const grpc::ServerContext& context) const;
  grpc::Status Info(v1::DatabaseInfo* out) const;
  grpc::Status Query(const v1::QueryNearestSegmentsRequest& request,
                     v1::QueryNearestSegmentsResponse* out) const;
  grpc::Status Stream(grpc::ServerContext* context, const v1::SynthesizeRequest& request,
                      bool admitted, grpc::ServerWriter<v1::SynthesizeStreamMessage>* writer,
                      CallStats* stats);
  // One line per request on stderr: method, frames, status, milliseconds.
  void Log(const char* method, const CallStats& stats, const grpc::Status& s,
           Clock::time_point t0) const;
  mutable std::mutex log_mu_;
  // Validation, conversion and the run itself, shared by both synthesis calls; `admitted`: within
  // the in-flight limit (the caller holds the call's slot).
  grpc::Status Run(grpc::ServerContext* context, const v1::SynthesizeRequest& request,
                   bool admitted, const std::function<void(const char*, double)>& progress,
                   v1::SynthesizeResponse* response, CallStats* stats);

  ServiceOptions options_;
  GeometryOptions geometry_;  // of request and catalog meshes: distance grid at grid_cell_m
  std::atomic<bool> ready_{false};
  std::atomic<bool> draining_{false};
  std::atomic<int> in_flight_{0};
  std::atomic<int> queries_in_flight_{0};
  std::atomic<Clock::rep> last_query_end_{0};
  std::atomic<Clock::rep> last_end_{0};  // last_synthesis_end()
  std::shared_ptr<const Database> db_;
  std::shared_ptr<const synth::Synthesizer> engine_;
  std::unique_ptr<MeshContentCache> meshes_;
  std::unique_ptr<MeshCache> catalog_;
  synth::WorkspacePool workspaces_;  // engine scratch, one per call in flight
  std::string content_hash_;
  std::array<std::optional<HandRig>, 2> graft_rigs_;  // the database's hands (FindHands)
};

// absl::Status → grpc::Status (same code and message, the message cut to kMaxStatusMessageBytes:
// gRPC refuses trailers over ~8 KiB, which the client would see as RESOURCE_EXHAUSTED).
inline constexpr size_t kMaxStatusMessageBytes = 4096;
grpc::Status ToGrpc(const absl::Status& s);

}  // namespace fingersynth::service
