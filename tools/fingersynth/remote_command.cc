// Remote commands: `fingersynth health|info|query --server ADDR` and `synthesize --server ADDR`
// (clients/cpp/client.h; ADDR may list several replicas, comma-separated, or be a dns: target).
#include <google/protobuf/util/json_util.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "absl/strings/str_join.h"
#include "clients/cpp/client.h"
#include "core/bvh.h"
#include "core/exit_codes.h"
#include "core/file_io.h"
#include "core/graft.h"
#include "core/progress.h"
#include "index/database.h"
#include "index/features.h"
#include "proto/convert_rpc.h"
#include "tools/fingersynth/commands.h"

namespace fingersynth::cli {
namespace {

namespace pb = ::fingersynth::v1;

int Fail(const std::string& what) {
  std::fprintf(stderr, "fingersynth: %s\n", what.c_str());
  return kExitFailure;
}
// The command line itself is wrong (docs/cli.md: exit 2).
int Usage(const std::string& what) {
  Fail(what);
  return kExitUsage;
}

// A server that cannot be reached or did not answer in time exits with kExitUnreachable (a
// pipeline may retry), any other refusal with 1 (docs/cli.md).
int FailRpc(const grpc::Status& s) {
  Fail(absl::StrCat("server: ", s.error_code(), " ", s.error_message()));
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
                 s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED
             ? kExitUnreachable
             : 1;
}

void PrintJson(const nlohmann::json& j) { std::printf("%s\n", j.dump(2).c_str()); }

// A client with the environment's TLS and token settings (clients/cpp/client.h
// ClientOptionsFromEnvironment, docs/deployment.md); a bad setting is a usage error.
client::Client MakeClient(const std::string& server, client::ClientOptions base = {}) {
  auto o = client::ClientOptionsFromEnvironment(base);
  if (!o.ok()) {
    Fail(std::string(o.status().message()));
    std::exit(kExitUsage);
  }
  return client::Client(server, *o);
}

// A message as JSON (proto3 mapping, proto field names, defaults printed).
bool PrintMessageJson(const google::protobuf::Message& msg) {
  google::protobuf::util::JsonPrintOptions o;
  o.add_whitespace = true;
  o.preserve_proto_field_names = true;
  o.always_print_primitive_fields = true;
  std::string text;
  if (!google::protobuf::util::MessageToJsonString(msg, &text, o).ok()) return false;
  std::printf("%s", text.c_str());
  return true;
}

// `fingersynth hands`: a BVH clip's hands found, and grafted with --graft, as the FindHands RPC
// answers (proto/convert_rpc.h FindHandsToProto, here or on --server).
struct HandsFlags {
  std::string bvh, db, server, hand_side;
  double unit_scale = 1;
  bool graft = false, json = false;
  double hand_length_m = 0;
  std::vector<double> palm_normal[2];
  double deadline_s = 60;
};

int RunHands(const HandsFlags& f) {
  if (!(f.unit_scale > 0) || !std::isfinite(f.unit_scale))
    return Usage("--unit-scale must be a finite number > 0");
  BvhReadOptions read;
  read.unit_scale = f.unit_scale;
  auto clip = ReadBvh(f.bvh, read);
  if (!clip.ok()) return Fail(std::string(clip.status().message()));
  proto::FindHandsQuery query;
  query.skeleton = clip->skeleton();
  if (!f.hand_side.empty()) {
    auto side = ParseSide(f.hand_side);
    if (!side.ok()) return Usage(absl::StrCat("--hand-side: ", side.status().message()));
    query.hand_side = *side;
  }
  query.graft = f.graft;
  if (f.hand_length_m != 0) query.graft_options.hand_length_m = f.hand_length_m;
  for (int s = 0; s < 2; ++s) {
    if (!f.palm_normal[s].empty()) {
      query.palm_normals[s] = Vec3(f.palm_normal[s][0], f.palm_normal[s][1], f.palm_normal[s][2]);
    }
  }
  pb::FindHandsRequest request;
  proto::FindHandsQueryToProto(query, &request);
  pb::FindHandsResponse response;
  if (!f.server.empty()) {
    client::ClientOptions co;
    co.deadline_s = f.deadline_s;
    client::Client c = MakeClient(f.server, co);
    if (grpc::Status s = c.FindHands(request, &response); !s.ok()) return FailRpc(s);
  } else {
    // The server's own path: the request's validation, then the database's rigs.
    auto checked = proto::FindHandsQueryFromProto(request, proto::TakeLimits{});
    if (!checked.ok()) return Fail(std::string(checked.status().message()));
    std::array<std::optional<HandRig>, 2> rigs;
    if (f.graft) {
      auto db = Database::Open(f.db);
      if (!db.ok()) return Fail(std::string(db.status().message()));
      for (const DbHand& h : (*db)->contents().hands) {
        if (h.present) PutGraftRig(RigOf(h), &rigs);
      }
    }
    if (absl::Status s = proto::FindHandsToProto(*checked, rigs, f.bvh, &response); !s.ok())
      return Fail(std::string(s.message()));
  }
  if (f.json) {
    if (!PrintMessageJson(response)) return Fail("the response is not convertible to JSON");
    return 0;
  }
  for (const pb::FoundHand& h : response.hands()) {
    std::printf("%s\n", h.note().c_str());
    if (!h.added().empty()) {
      std::printf("  added %d joints: %s\n", h.added_size(), absl::StrJoin(h.added(), " ").c_str());
    }
  }
  return 0;
}

}  // namespace

absl::StatusOr<std::array<std::optional<HandRig>, 2>> RemoteGraftRigs(const std::string& server,
                                                                      double deadline_s) {
  client::ClientOptions co;
  co.deadline_s = deadline_s;
  client::Client c = MakeClient(server, co);
  pb::DatabaseInfo msg;
  const grpc::Status s = c.Info(&msg);
  if (!s.ok()) {
    return absl::UnavailableError(absl::StrCat(
        "server ", server, ": GetDatabaseInfo: ", s.error_code(), " ", s.error_message()));
  }
  FS_ASSIGN_OR_RETURN(const proto::ServerInfo info,
                      WithContext(proto::DatabaseInfoFromProto(msg), "server " + server));
  std::array<std::optional<HandRig>, 2> rigs;
  for (const proto::HandSummary& h : info.hands) {
    FS_ASSIGN_OR_RETURN(const HandRig rig, WithContext(proto::RigOf(h), "server " + server));
    PutGraftRig(rig, &rigs);
  }
  return rigs;
}

int RunRemoteSynthesize(const SynthesizeFlags& flags, const std::string& server,
                        double deadline_s) {
  auto take = LoadTake(flags.take);
  if (!take.ok()) return Fail(std::string(take.status().message()));
  // Every option that differs from the engine's defaults travels (synth/option_table.h); the server
  // keeps its shared engine for requests without any. The BVH files are written from the channels.
  const synth::SynthesisOptions defaults;
  const proto::ResponseParts parts{.tracks = false, .channels = true, .bvh = false};
  pb::SynthesizeRequest request;
  proto::SynthesizeRequestToProto(*take, flags.options, &defaults, parts, &request);
  client::ClientOptions co;
  co.deadline_s = deadline_s;
  client::Client c = MakeClient(server, co);
  pb::SynthesizeResponse response;
  const auto t0 = std::chrono::steady_clock::now();
  grpc::Status s;
  {
    Progress progress(absl::StrCat("synthesize ", take->name, " on ", server), 1000);
    s = c.SynthesizeStream(request, &response, [&](const std::string& stage, double fraction) {
      progress.Update(static_cast<long>(fraction * 1000), stage);
    });
    progress.Finish();
  }
  if (!s.ok()) return FailRpc(s);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  auto output = proto::SynthesizeResponseFromProto(response, *take, parts);
  if (!output.ok()) return Fail(absl::StrCat("server response: ", output.status().message()));
  std::error_code ec;
  std::filesystem::create_directories(flags.out, ec);
  if (ec) return Fail(absl::StrCat(flags.out, ": cannot create folder: ", ec.message()));
  for (size_t m = 0; m < take->motions.size(); ++m) {
    bool has_hand = false;
    for (const TakeHand& h : take->hands) has_hand = has_hand || h.motion == static_cast<int>(m);
    if (!has_hand) continue;
    const std::string path =
        (std::filesystem::path(flags.out) / (take->motions[m].id + ".bvh")).string();
    if (absl::Status w = WriteBvh(output->motions[m], path); !w.ok())
      return Fail(std::string(w.message()));
    std::printf("wrote %s\n", path.c_str());
  }
  if (absl::Status w = WriteSynthesisGlb(*take, output->motions, flags.out); !w.ok())
    return Fail(std::string(w.message()));
  const std::string report = (std::filesystem::path(flags.out) / "report.json").string();
  if (absl::Status w = WriteFileAtomically(report, output->report_json); !w.ok())
    return Fail(std::string(w.message()));
  std::printf("wrote %s\n", report.c_str());
  const double clip = take->num_frames() * take->frame_time();
  std::printf("%d frames (%.1f s) in %.3f s over RPC: %.1f× real time\n", take->num_frames(), clip,
              wall, clip / wall);
  return 0;
}

void RegisterRemoteCommands(CLI::App& app) {
  static std::string server;
  {
    auto* cmd = app.add_subcommand(
        "hands",
        "A BVH clip's hands as the server's rules find them; --graft adds finger-less "
        "wrists the database's hand (the FindHands RPC)");
    static HandsFlags f;
    cmd->add_option("--bvh", f.bvh, "The clip")->required();
    auto* db = cmd->add_option("--db", f.db, "Database whose hand rig is grafted (in process)");
    auto* srv = cmd->add_option("--server", f.server, "Or: ask a fingersynth-server (HOST:PORT)");
    db->excludes(srv);
    cmd->add_option("--unit-scale", f.unit_scale, "Metres per file unit")->capture_default_str();
    cmd->add_option("--hand-side", f.hand_side,
                    "left|right: the side of a one-hand rig whose names carry no side");
    cmd->add_flag("--graft", f.graft,
                  "Graft the database's hand onto wrists without five finger chains");
    cmd->add_option("--hand-length-m", f.hand_length_m,
                    "A grafted hand's length, wrist to the middle finger's last joint (default: "
                    "from the forearm, core/graft.h)");
    cmd->add_option("--left-palm-normal", f.palm_normal[0],
                    "A grafted left hand's palm direction in the clip's rest pose (X Y Z)")
        ->expected(3);
    cmd->add_option("--right-palm-normal", f.palm_normal[1], "As --left-palm-normal")->expected(3);
    cmd->add_option("--deadline-s", f.deadline_s, "With --server: the call's deadline (seconds)")
        ->capture_default_str();
    cmd->add_flag("--json", f.json,
                  "Print the FindHandsResponse message as JSON (proto field names), as the RPC "
                  "returns it");
    cmd->callback([&]() {
      if (f.graft && f.db.empty() && f.server.empty())
        std::exit(Usage("--graft needs the database's rig: --db or --server"));
      std::exit(RunHands(f));
    });
  }
  {
    auto* cmd = app.add_subcommand("health", "Ask a server (grpc.health.v1) whether it is SERVING");
    cmd->add_option("--server", server, "HOST:PORT (or several, comma-separated)")->required();
    static bool json = false;
    cmd->add_flag("--json", json, "Print {server, status, serving, error} as JSON");
    cmd->callback([&]() {
      // Unchecked: a loading or draining server's own NOT_SERVING, not the channel's refusal.
      client::Client c = MakeClient(server, {.health_checked = false});
      std::string status = "UNREACHABLE";
      const grpc::Status s = c.Health(&status);
      if (s.ok()) status = "SERVING";
      if (json) {
        PrintJson({{"server", server},
                   {"status", status},
                   {"serving", s.ok()},
                   {"error", s.ok() ? "" : s.error_message()}});
      } else {
        std::printf("%s: %s\n", server.c_str(),
                    s.ok() || status != "UNREACHABLE" ? status.c_str() : s.error_message().c_str());
      }
      // Not serving (loading, draining): 1; not reachable at all: kExitUnreachable.
      std::exit(s.ok() ? 0 : (status == "UNREACHABLE" ? kExitUnreachable : 1));
    });
  }
  {
    auto* cmd = app.add_subcommand("info", "What a server serves (database, rig, classes, limits)");
    cmd->add_option("--server", server, "HOST:PORT (or several, comma-separated)")->required();
    static bool json = false;
    cmd->add_flag("--json", json,
                  "Print the DatabaseInfo message as JSON (proto3 mapping, proto field names)");
    cmd->callback([&]() {
      client::Client c = MakeClient(server);
      pb::DatabaseInfo info;
      const grpc::Status s = c.Info(&info);
      if (!s.ok()) std::exit(FailRpc(s));
      if (auto checked = proto::DatabaseInfoFromProto(info); !checked.ok()) {
        std::exit(Fail(absl::StrCat("server response: ", checked.status().message())));
      }
      if (json) {
        if (!PrintMessageJson(info)) std::exit(Fail("server response: not convertible to JSON"));
      } else {
        std::printf("%s", info.DebugString().c_str());
      }
      std::exit(0);
    });
  }
  {
    auto* cmd = app.add_subcommand(
        "query", "k nearest database segments of a stretch of a take's wrist motion");
    static std::string take_path, side = "right", collider;
    static int begin = 0, end = -1, k = 5;
    cmd->add_option("--server", server, "HOST:PORT (or several, comma-separated)")->required();
    cmd->add_option("--take", take_path, "Take JSON file")->required();
    cmd->add_option("--side", side, "Hand: left or right")->capture_default_str();
    cmd->add_option("--begin", begin, "First frame")->capture_default_str();
    cmd->add_option("--end", end, "One past the last frame (-1: begin + 60)")
        ->capture_default_str();
    cmd->add_option("--collider", collider,
                    "Collider name: an interaction query in its frame (default: free)");
    cmd->add_option("--k", k, "Matches")->capture_default_str();
    static bool json = false;
    cmd->add_flag("--json", json,
                  "Print {matches: [{segment, distance, take, frame_begin, frame_end}]} as JSON");
    cmd->callback([&]() {
      auto take = LoadTake(take_path);
      if (!take.ok()) std::exit(Fail(std::string(take.status().message())));
      int hand = -1, col = -1;
      for (size_t h = 0; h < take->hands.size(); ++h) {
        if (side == SideName(take->hands[h].side)) hand = static_cast<int>(h);
      }
      if (hand < 0) std::exit(Usage("no " + side + " hand in " + take_path));
      for (size_t c = 0; c < take->colliders.size(); ++c) {
        if (take->colliders[c].name == collider) col = static_cast<int>(c);
      }
      if (!collider.empty() && col < 0)
        std::exit(Usage("no collider '" + collider + "' in " + take_path));
      const int e = end < 0 ? std::min(take->num_frames(), begin + 60) : end;
      if (begin < 0 || e <= begin || e > take->num_frames())
        std::exit(Usage("frames out of range"));
      client::Client c = MakeClient(server);
      pb::DatabaseInfo info_msg;
      if (grpc::Status s = c.Info(&info_msg); !s.ok()) std::exit(FailRpc(s));
      auto info = proto::DatabaseInfoFromProto(info_msg);
      if (!info.ok()) std::exit(Fail(absl::StrCat("server response: ", info.status().message())));
      proto::SegmentQuery query;
      query.side = take->hands[hand].side;
      query.kind = col < 0 ? SegmentKind::kFree : SegmentKind::kInteraction;
      if (col >= 0) query.collider_class = take->colliders[col].class_name;
      query.k = k;
      query.trajectories.push_back(
          SegmentWristTrajectory(*take, hand, col, begin, e, info->feature_up_axis));
      pb::QueryNearestSegmentsRequest req;
      proto::SegmentQueryToProto(query, &req);
      pb::QueryNearestSegmentsResponse resp;
      if (grpc::Status s = c.Query(req, &resp); !s.ok()) std::exit(FailRpc(s));
      auto matches = proto::SearchResultFromProto(resp, 1, k);
      if (!matches.ok())
        std::exit(Fail(absl::StrCat("server response: ", matches.status().message())));
      nlohmann::json list = nlohmann::json::array();
      for (const proto::SegmentMatch& m : matches->front()) {
        if (json) {
          list.push_back({{"segment", m.segment_id},
                          {"distance", m.distance},
                          {"take", m.take},
                          {"frame_begin", m.frame_begin},
                          {"frame_end", m.frame_end}});
        } else {
          std::printf("segment %6d  distance %.6f  %s [%d, %d)\n", m.segment_id, m.distance,
                      m.take.c_str(), m.frame_begin, m.frame_end);
        }
      }
      if (json) PrintJson({{"server", server}, {"take", take_path}, {"matches", list}});
      std::exit(0);
    });
  }
}

}  // namespace fingersynth::cli
