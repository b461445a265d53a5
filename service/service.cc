#include "service/service.h"

#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "core/hash.h"
#include "index/features.h"
#include "service/security.h"
#include "synth/option_table.h"

namespace fingersynth::service {
namespace pb = ::fingersynth::v1;
namespace {

// Counts a call against the in-flight limit for its lifetime, and stamps its end.
class InFlight {
 public:
  using Clock = std::chrono::steady_clock;
  InFlight(std::atomic<int>* counter, int limit, std::atomic<Clock::rep>* last_end)
      : counter_(counter), last_end_(last_end) {
    admitted_ = counter_->fetch_add(1) < limit;
  }
  ~InFlight() {
    last_end_->store(Clock::now().time_since_epoch().count());
    counter_->fetch_sub(1);
  }
  bool admitted() const { return admitted_; }

 private:
  std::atomic<int>* counter_;
  std::atomic<Clock::rep>* last_end_;
  bool admitted_;
};

std::string MeshKey(const TriangleMesh& m) {
  const uint64_t hv = Fnv1a(m.vertices.data(), m.vertices.size() * sizeof(Vec3));
  const uint64_t hf = Fnv1a(m.faces.data(), m.faces.size() * sizeof(Eigen::Vector3i), hv);
  return absl::StrCat(m.vertices.size(), ":", m.faces.size(), ":", hv, ":", hf);
}

bool SameMesh(const TriangleMesh& a, const TriangleMesh& b) {
  return a.vertices.size() == b.vertices.size() && a.faces.size() == b.faces.size() &&
         std::memcmp(a.vertices.data(), b.vertices.data(), a.vertices.size() * sizeof(Vec3)) == 0 &&
         std::memcmp(a.faces.data(), b.faces.data(), a.faces.size() * sizeof(Eigen::Vector3i)) == 0;
}

// Deadline passed → DEADLINE_EXCEEDED, client gone → CANCELLED. `server_cap` is when the server's
// own limit per call (ServiceOptions::max_call_s) ends the call, if that is sooner.
grpc::Status Stopped(
    grpc::ServerContext* context,
    std::chrono::system_clock::time_point server_cap = std::chrono::system_clock::time_point::max(),
    double max_call_s = 0) {
  const auto now = std::chrono::system_clock::now();
  if (server_cap < context->deadline() && server_cap <= now) {
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                        absl::StrCat("the server's limit of ", max_call_s,
                                     " s per call (--max-call-s) passed during synthesis"));
  }
  if (context->deadline() <= now) {
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "deadline exceeded during synthesis");
  }
  return grpc::Status(grpc::StatusCode::CANCELLED, "cancelled by the client");
}

}  // namespace

grpc::Status ToGrpc(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  std::string message(s.message());
  if (message.size() > kMaxStatusMessageBytes) {
    const size_t more = message.size() - kMaxStatusMessageBytes;
    size_t cut = kMaxStatusMessageBytes;
    while (cut > 0 && (static_cast<unsigned char>(message[cut]) & 0xc0) == 0x80) --cut;  // UTF-8
    message = absl::StrCat(message.substr(0, cut), "… (", more, " more bytes)");
  }
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), message);
}

grpc::Status FingerSynthesisService::Authorize(const grpc::ServerContext& context) const {
  if (!options_.token || BearerMatches(context, *options_.token)) return grpc::Status::OK;
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      "this server needs a bearer token (authorization: Bearer <token>)");
}

absl::Status ServiceOptions::Validate() const {
  if (max_frames < 1) return absl::InvalidArgumentError("max_frames must be ≥ 1");
  if (max_channels < 1) return absl::InvalidArgumentError("max_channels must be ≥ 1");
  if (max_work < 1) return absl::InvalidArgumentError("max_work must be ≥ 1");
  if (!(max_call_s >= 0) || !std::isfinite(max_call_s))
    return absl::InvalidArgumentError("max_call_s must be finite and ≥ 0 (0: no limit)");
  if (max_in_flight < 1) return absl::InvalidArgumentError("max_in_flight must be ≥ 1");
  if (max_queries < 1 || max_query_k < 1 || max_query_k > Database::kMaxK) {
    return absl::InvalidArgumentError(
        absl::StrCat("max_queries ≥ 1, max_query_k in [1, ", Database::kMaxK, "]"));
  }
  if (max_mesh_vertices < 3 || max_mesh_faces < 1)
    return absl::InvalidArgumentError("mesh limits too small");
  if (!(grid_cell_m > 0)) return absl::InvalidArgumentError("grid_cell_m must be > 0");
  if (mesh_cache_entries < 0) return absl::InvalidArgumentError("mesh_cache_entries must be ≥ 0");
  if (mesh_cache_mib < 0) return absl::InvalidArgumentError("mesh_cache_mib must be ≥ 0");
  if (max_queries_in_flight < 1)
    return absl::InvalidArgumentError("max_queries_in_flight must be ≥ 1");
  if (max_query_matches < 1) return absl::InvalidArgumentError("max_query_matches must be ≥ 1");
  if (stream_chunk_bytes < 1024)
    return absl::InvalidArgumentError("stream_chunk_bytes must be ≥ 1024");
  return absl::OkStatus();
}

int ServiceOptions::ReceiveLimitBytes() const {
  const double bytes = 9.0 * max_frames * max_channels + 9.0 * 3 * max_mesh_vertices +
                       6.0 * 3 * max_mesh_faces + 16.0 * (1 << 20);
  return bytes >= INT_MAX ? INT_MAX : static_cast<int>(bytes);
}

absl::StatusOr<std::shared_ptr<const MeshGeometry>> MeshContentCache::Get(
    TriangleMesh mesh, const GeometryOptions& geometry) {
  // The same mesh at another grid cell is another entry.
  const std::string key =
      absl::StrCat(MeshKey(mesh), geometry.distance_grid ? geometry.grid.cell_m : 0.0);
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = meshes_.find(key);
    if (it != meshes_.end() && SameMesh(it->second.first->mesh(), mesh)) {
      order_.splice(order_.begin(), order_, it->second.second);
      return it->second.first;
    }
  }
  // Built outside the lock (a distance grid takes a while); two requests with the same new mesh
  // may both build it, and the second insert is dropped.
  const std::string source = mesh.source;
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const MeshGeometry> g,
                      MeshGeometry::Build(std::move(mesh), geometry));
  const int64_t size = static_cast<int64_t>(g->ApproxBytes());
  if (capacity_ == 0 || size > max_bytes_) return g;
  std::lock_guard<std::mutex> lock(mu_);
  if (meshes_.count(key) == 0) {
    order_.push_front(key);
    meshes_[key] = {g, order_.begin()};
    bytes_ += size;
    while (static_cast<int>(meshes_.size()) > capacity_ || bytes_ > max_bytes_) {
      auto last = meshes_.find(order_.back());
      bytes_ -= static_cast<int64_t>(last->second.first->ApproxBytes());
      meshes_.erase(last);
      order_.pop_back();
    }
  }
  return g;
}

size_t MeshContentCache::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return meshes_.size();
}

int64_t MeshContentCache::bytes() const {
  std::lock_guard<std::mutex> lock(mu_);
  return bytes_;
}

FingerSynthesisService::FingerSynthesisService(ServiceOptions options)
    : options_(std::move(options)) {
  geometry_.distance_grid = true;
  geometry_.grid.cell_m = options_.grid_cell_m;
  meshes_ = std::make_unique<MeshContentCache>(options_.mesh_cache_entries,
                                               options_.mesh_cache_mib << 20);
  catalog_ = std::make_unique<MeshCache>();
}

absl::Status FingerSynthesisService::Load(const std::string& db_path) {
  FS_RETURN_IF_ERROR(options_.Validate());
  FS_ASSIGN_OR_RETURN(db_, Database::Open(db_path));
  FS_ASSIGN_OR_RETURN(engine_, synth::Synthesizer::Create(db_));
  // Per-database indexes built now, not by the first calls (synth/frame_stage.h).
  FS_RETURN_IF_ERROR(engine_->Prewarm());
  for (const DbHand& h : db_->contents().hands) {
    if (h.present) PutGraftRig(RigOf(h), &graft_rigs_);
  }
  ready_.store(true);
  return absl::OkStatus();
}

grpc::Status FingerSynthesisService::Available() const {
  if (draining_.load())
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
  if (!ready_.load())
    return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the database is still loading");
  return grpc::Status::OK;
}

grpc::Status FingerSynthesisService::GetDatabaseInfo(grpc::ServerContext* context,
                                                     const pb::GetDatabaseInfoRequest*,
                                                     pb::DatabaseInfo* out) {
  const Clock::time_point t0 = Clock::now();
  grpc::Status s = Authorize(*context);
  if (s.ok()) s = Info(out);
  Log("GetDatabaseInfo", {}, s, t0);
  return s;
}

grpc::Status FingerSynthesisService::Info(pb::DatabaseInfo* out) const {
  if (grpc::Status s = Available(); !s.ok()) return s;
  proto::ServerInfo info = proto::DescribeDatabase(
      db_->contents(), options_.expose_host_details
                           ? db_->path()
                           : std::filesystem::path(db_->path()).filename().string());
  if (!options_.catalog_root.empty()) info.catalog_classes = info.collider_classes;
  info.max_frames = options_.max_frames;
  info.max_work = options_.max_work;
  info.max_in_flight = options_.max_in_flight;
  info.max_receive_bytes = options_.ReceiveLimitBytes();
  info.server_version = "fingersynth-server 0.1";
  info.server_instance = instance;
  info.synthesis_in_flight = in_flight_.load();
  proto::DatabaseInfoToProto(info, out);
  return grpc::Status::OK;
}

grpc::Status FingerSynthesisService::FindHands(grpc::ServerContext* context,
                                               const pb::FindHandsRequest* req,
                                               pb::FindHandsResponse* out) {
  const Clock::time_point t0 = Clock::now();
  grpc::Status s = Authorize(*context);
  if (s.ok()) s = Available();
  {
    // A cheap call, in the queries' pool.
    InFlight slot(&queries_in_flight_, options_.max_queries_in_flight, &last_query_end_);
    if (s.ok() && !slot.admitted()) {
      s = grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("more than ", options_.max_queries_in_flight, " queries in flight"));
    }
    if (s.ok()) {
      proto::TakeLimits limits;
      limits.max_frames = options_.max_frames;
      auto query = proto::FindHandsQueryFromProto(*req, limits);
      s = query.ok() ? ToGrpc(proto::FindHandsToProto(*query, graft_rigs_, "skeleton", out))
                     : ToGrpc(query.status());
    }
  }
  Log("FindHands", {}, s, t0);
  return s;
}

grpc::Status FingerSynthesisService::QueryNearestSegments(
    grpc::ServerContext* context, const pb::QueryNearestSegmentsRequest* req,
    pb::QueryNearestSegmentsResponse* out) {
  const Clock::time_point t0 = Clock::now();
  grpc::Status s = Authorize(*context);
  {
    InFlight slot(&queries_in_flight_, options_.max_queries_in_flight, &last_query_end_);
    if (s.ok() && !slot.admitted()) {
      s = grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("more than ", options_.max_queries_in_flight, " queries in flight"));
    }
    if (s.ok()) s = Query(*req, out);
  }
  Log("QueryNearestSegments", {}, s, t0);
  return s;
}

grpc::Status FingerSynthesisService::Query(const pb::QueryNearestSegmentsRequest& request,
                                           pb::QueryNearestSegmentsResponse* out) const {
  if (grpc::Status s = Available(); !s.ok()) return s;
  const proto::SegmentQueryLimits limits{.max_queries = options_.max_queries,
                                         .max_k = options_.max_query_k,
                                         .max_frames = options_.max_frames};
  auto query = proto::SegmentQueryHeaderFromProto(request, limits);
  if (!query.ok()) return ToGrpc(query.status());
  // The response's size, before any work: queries × k matches.
  if (const int64_t matches = static_cast<int64_t>(request.queries_size()) * query->k;
      matches > options_.max_query_matches) {
    return ToGrpc(absl::ResourceExhaustedError(
        absl::StrCat("queries × k = ", request.queries_size(), " × ", query->k, " = ", matches,
                     " matches, above the server's limit of ", options_.max_query_matches,
                     " per call (split the call)")));
  }
  const int partition = db_->FindPartition(query->side, query->kind);
  if (partition < 0) {
    return ToGrpc(absl::FailedPreconditionError(absl::StrCat(
        "the database has no ", request.side(), " ", SegmentKindName(query->kind), " segments")));
  }
  // The trajectories one at a time into the raw features the index takes.
  const int n = request.queries_size();
  const int dim = db_->raw_dim();
  std::vector<float> raw(static_cast<size_t>(n) * dim);
  for (int q = 0; q < n; ++q) {
    auto t = proto::QueryTrajectoryFromProto(request, q, limits);
    if (!t.ok()) return ToGrpc(t.status());
    const std::vector<float> f = RawFeature(*t, db_->feature_spec());
    std::copy(f.begin(), f.end(), raw.begin() + static_cast<size_t>(q) * dim);
  }
  DatabaseSearchResult result;
  if (absl::Status s = db_->Search(partition, raw.data(), n, dim, query->k, &result); !s.ok())
    return ToGrpc(s);
  return ToGrpc(proto::SearchResultToProto(result, n, query->k, db_->contents(), out));
}

grpc::Status FingerSynthesisService::Run(grpc::ServerContext* context,
                                         const pb::SynthesizeRequest& req, bool admitted,
                                         const std::function<void(const char*, double)>& progress,
                                         pb::SynthesizeResponse* out, CallStats* stats) {
  if (grpc::Status s = Authorize(*context); !s.ok()) return s;
  if (grpc::Status s = Available(); !s.ok()) return s;
  if (!admitted) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("more than ", options_.max_in_flight, " synthesis calls in flight"));
  }
  // Cheap limits first (before any mesh is built).
  const proto::TakeSize size = proto::TakeSizeOfProto(req.take());
  stats->frames = size.num_frames;
  const Clock::time_point t_convert = Clock::now();
  if (size.num_frames > options_.max_frames) {
    return ToGrpc(absl::ResourceExhaustedError(absl::StrCat(
        "take: ", size.num_frames, " frames, above the server's limit of ", options_.max_frames)));
  }
  if (size.channels > options_.max_channels) {
    return ToGrpc(absl::ResourceExhaustedError(
        absl::StrCat("take: ", size.channels, " channels per frame, above the server's limit of ",
                     options_.max_channels)));
  }
  if (const int64_t work = size.work(); work > options_.max_work) {
    return ToGrpc(absl::ResourceExhaustedError(
        absl::StrCat("take: work frames × hands × colliders = ", work,
                     ", above the server's budget of ", options_.max_work)));
  }
  if (options_.refuse_unknown_classes) {
    for (int i = 0; i < req.take().colliders_size(); ++i) {
      const std::string& cls = req.take().colliders(i).class_name();
      bool known = false;
      for (const DbClass& k : db_->contents().classes) known = known || k.name == cls;
      if (!known) {
        std::string classes;
        for (const DbClass& k : db_->contents().classes)
          absl::StrAppend(&classes, classes.empty() ? "" : ", ", k.name);
        return ToGrpc(absl::FailedPreconditionError(
            absl::StrCat("take.colliders[", i, "].class_name: '", LogField(cls, 64),
                         "' has no variants in the database (", classes,
                         "), and this server refuses unknown classes (--unknown-classes refuse)")));
      }
    }
  }
  // The request's options (synth/option_table.h, every one of them), then the take with its
  // meshes built at the request's grid cell.
  synth::SynthesisOptions options;
  GeometryOptions request_geometry = geometry_;
  if (absl::Status parsed = proto::SynthesisOptionsFromRequest(req, &options, &request_geometry);
      !parsed.ok()) {
    return ToGrpc(parsed);
  }
  // Mesh preparation (trees and distance grids) and the engine stop when the call is abandoned, its
  // deadline passes or the server's own limit per call does (--max-call-s: what no work budget
  // foresees, such as a hand inside a collider making the correction try every fallback), and so
  // free the call's slot at once.
  const auto server_cap = options_.max_call_s > 0
                              ? std::chrono::system_clock::now() +
                                    std::chrono::duration_cast<std::chrono::system_clock::duration>(
                                        std::chrono::duration<double>(options_.max_call_s))
                              : std::chrono::system_clock::time_point::max();
  auto stop = [context, server_cap] {
    const auto now = std::chrono::system_clock::now();
    return context->IsCancelled() || context->deadline() <= now || server_cap <= now;
  };
  request_geometry.cancelled = stop;
  proto::TakeFromProtoOptions conv;
  conv.limits.max_frames = options_.max_frames;
  conv.limits.max_mesh_vertices = options_.max_mesh_vertices;
  conv.limits.max_mesh_faces = options_.max_mesh_faces;
  conv.build_mesh = [this, request_geometry](TriangleMesh mesh) {
    return meshes_->Get(std::move(mesh), request_geometry);
  };
  if (!options_.catalog_root.empty()) {
    conv.catalog =
        [this, request_geometry](
            const std::string& cls) -> absl::StatusOr<std::shared_ptr<const MeshGeometry>> {
      for (const DbClass& k : db_->contents().classes) {
        if (k.name != cls) continue;
        return catalog_->Get((std::filesystem::path(options_.catalog_root) / k.mesh).string(),
                             MeshLoadOptions{}, request_geometry);
      }
      return absl::NotFoundError("no class '" + cls + "' in the database's catalog");
    };
  }
  auto take = proto::TakeFromProto(req.take(), conv);
  if (!take.ok()) {
    if (take.status().code() == absl::StatusCode::kCancelled)
      return Stopped(context, server_cap, options_.max_call_s);
    return ToGrpc(take.status());
  }
  stats->convert_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_convert).count();
  const synth::Synthesizer* engine = engine_.get();
  std::shared_ptr<const synth::Synthesizer> custom;
  if (OptionsJson(options) != OptionsJson(synth::SynthesisOptions{})) {
    auto e = synth::Synthesizer::Create(db_, options, engine_.get());
    if (!e.ok())
      return ToGrpc(absl::InvalidArgumentError(absl::StrCat("options: ", e.status().message())));
    custom = *e;
    engine = custom.get();
  }
  const Clock::time_point t_engine = Clock::now();
  // A workspace of the pool (one per concurrent call, reused across calls: calls allocate little).
  const synth::WorkspacePool::Handle workspace = workspaces_.Acquire();
  auto result = engine->Run(*take, synth::RunControl{progress, stop}, workspace.get());
  stats->engine_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_engine).count();
  const Clock::time_point t_response = Clock::now();
  if (!result.ok()) {
    if (result.status().code() == absl::StatusCode::kCancelled)
      return Stopped(context, server_cap, options_.max_call_s);
    return ToGrpc(result.status());
  }
  std::vector<proto::SynthesizedHand> hands;
  for (const synth::HandSynthesis& h : result->hands) hands.push_back({h.take_hand, h.joints});
  const absl::Status written = proto::SynthesizeResponseToProto(
      *take, result->motions, hands, result->ReportJson(*take, *db_),
      proto::ResponsePartsFromProto(req), out);
  if (!written.ok()) return ToGrpc(written);
  stats->response_ms = std::chrono::duration<double, std::milli>(Clock::now() - t_response).count();
  return grpc::Status::OK;
}

void FingerSynthesisService::Log(const char* method, const CallStats& st, const grpc::Status& s,
                                 Clock::time_point t0) const {
  if (!options_.log_calls) return;
  const double ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  std::string stages;
  if (st.frames > 0) {
    stages = absl::StrCat(" convert_ms=", static_cast<int>(st.convert_ms),
                          " engine_ms=", static_cast<int>(st.engine_ms),
                          " response_ms=", static_cast<int>(st.response_ms));
  }
  std::lock_guard<std::mutex> lock(log_mu_);
  std::fprintf(stderr, "fingersynth-server: method=%s frames=%d status=%s ms=%.1f%s%s%s\n", method,
               st.frames,
               absl::StatusCodeToString(static_cast<absl::StatusCode>(s.error_code())).c_str(), ms,
               stages.c_str(),
               s.ok() ? "" : " error=", s.ok() ? "" : LogField(s.error_message()).c_str());
}

grpc::Status FingerSynthesisService::Synthesize(grpc::ServerContext* context,
                                                const pb::SynthesizeRequest* req,
                                                pb::SynthesizeResponse* out) {
  const Clock::time_point t0 = Clock::now();
  CallStats stats;
  grpc::Status s;
  {
    InFlight slot(&in_flight_, options_.max_in_flight, &last_end_);
    s = Run(context, *req, slot.admitted(), {}, out, &stats);
  }
  Log("Synthesize", stats, s, t0);
  return s;
}

grpc::Status FingerSynthesisService::SynthesizeStream(
    grpc::ServerContext* context, const pb::SynthesizeRequest* req,
    grpc::ServerWriter<pb::SynthesizeStreamMessage>* writer) {
  const Clock::time_point t0 = Clock::now();
  CallStats stats;
  grpc::Status s;
  {
    // The slot covers the result chunks' writes too.
    InFlight slot(&in_flight_, options_.max_in_flight, &last_end_);
    s = Stream(context, *req, slot.admitted(), writer, &stats);
  }
  Log("SynthesizeStream", stats, s, t0);
  return s;
}

grpc::Status FingerSynthesisService::Stream(grpc::ServerContext* context,
                                            const pb::SynthesizeRequest& request, bool admitted,
                                            grpc::ServerWriter<pb::SynthesizeStreamMessage>* writer,
                                            CallStats* stats) {
  const pb::SynthesizeRequest* req = &request;
  pb::SynthesizeResponse response;
  Clock::time_point last = Clock::now() - std::chrono::seconds(1);
  auto progress = [&](const char* stage, double fraction) {
    // At most ten progress messages a second.
    if (Clock::now() - last < std::chrono::milliseconds(100)) return;
    last = Clock::now();
    pb::SynthesizeStreamMessage msg;
    proto::ProgressToProto(stage, fraction, &msg);
    writer->Write(msg);
  };
  grpc::Status s = Run(context, *req, admitted, progress, &response, stats);
  if (!s.ok()) return s;
  const std::string data = response.SerializeAsString();
  const int count = proto::ResultChunkCount(data.size(), options_.stream_chunk_bytes);
  for (int i = 0; i < count; ++i) {
    if (context->IsCancelled()) return Stopped(context);
    pb::SynthesizeStreamMessage msg;
    proto::ResultChunkToProto(data, options_.stream_chunk_bytes, i, &msg);
    if (!writer->Write(msg)) return Stopped(context);
  }
  return grpc::Status::OK;
}

}  // namespace fingersynth::service
