#include "proto/convert_rpc.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/str_cat.h"

namespace fingersynth::proto {
namespace {

absl::Status Invalid(const std::string& field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

absl::Status Internal(const std::string& what) {
  return absl::InternalError(absl::StrCat("engine output: ", what));
}

int FindMotion(const Take& take, const std::string& id) {
  for (size_t i = 0; i < take.motions.size(); ++i) {
    if (take.motions[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

}  // namespace

// --- GetDatabaseInfo ---------------------------------------------------------------------------

ServerInfo DescribeDatabase(const DatabaseContents& c, const std::string& path) {
  ServerInfo info;
  const nlohmann::json manifest =
      nlohmann::json::parse(c.manifest_json, nullptr, /*allow_exceptions=*/false);
  info.name = manifest.is_object() && manifest.contains("name") && manifest["name"].is_string()
                  ? manifest["name"].get<std::string>()
                  : path;
  info.path = path;
  info.build_id = c.build_id;
  info.num_segments = c.num_segments();
  info.num_takes = static_cast<int>(c.takes.size());
  info.frame_time_s = c.takes.empty() ? 0 : c.takes.front().frame_time;
  for (const DbHand& h : c.hands) {
    if (!h.present) continue;
    HandSummary hs;
    hs.side = h.side;
    hs.num_joints = h.num_joints();
    for (const DbSegment& s : c.segments) hs.num_segments += s.hand == static_cast<int>(h.side);
    int j0 = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      hs.joints_per_finger[f] = h.chain_lengths[f];
      double length = 0;  // base joint → last joint: the rest offsets of joints 1 … n−1
      for (int j = j0 + 1; j < j0 + h.chain_lengths[f]; ++j) {
        length += Vec3(h.rest_offsets[3 * j], h.rest_offsets[3 * j + 1], h.rest_offsets[3 * j + 2])
                      .norm();
      }
      hs.chain_lengths_m[f] = length;
      j0 += h.chain_lengths[f];
    }
    const HandRig rig =
        RigOfRecords(h.side, h.chain_lengths, h.rest_offsets, h.rotations, h.num_frames());
    hs.rest_offsets_m = rig.rest_offsets;
    hs.mirrored = rig.mirrored;
    info.hands.push_back(hs);
  }
  for (const DbClass& k : c.classes) info.collider_classes.push_back(k.name);
  info.feature_samples = c.features.samples;
  info.feature_up_axis = c.features.up_axis;
  return info;
}

absl::StatusOr<HandRig> RigOf(const HandSummary& hand) {
  if (hand.rest_offsets_m.empty() ||
      static_cast<int>(hand.rest_offsets_m.size()) != hand.num_joints) {
    return absl::FailedPreconditionError(
        absl::StrCat("the server's ", SideName(hand.side),
                     " hand comes without its rig (HandInfo.rest_offsets_m): an older server?"));
  }
  HandRig rig;
  rig.side = hand.side;
  rig.mirrored = hand.mirrored;
  rig.chain_lengths = hand.joints_per_finger;
  rig.rest_offsets = hand.rest_offsets_m;
  return rig;
}

void DatabaseInfoToProto(const ServerInfo& info, pb::DatabaseInfo* out) {
  out->Clear();
  out->set_name(info.name);
  out->set_path(info.path);
  out->set_build_id(info.build_id);
  out->set_num_segments(info.num_segments);
  out->set_num_takes(info.num_takes);
  out->set_frame_time_s(info.frame_time_s);
  for (const HandSummary& h : info.hands) {
    pb::HandInfo* hi = out->add_hands();
    hi->set_side(SideName(h.side));
    hi->set_num_joints(h.num_joints);
    hi->set_num_segments(h.num_segments);
    for (int f = 0; f < kNumFingers; ++f) {
      hi->add_joints_per_finger(h.joints_per_finger[f]);
      hi->add_chain_lengths_m(h.chain_lengths_m[f]);
    }
    for (const Vec3& o : h.rest_offsets_m) {
      for (int k = 0; k < 3; ++k) hi->add_rest_offsets_m(o[k]);
    }
    hi->set_mirrored(h.mirrored);
  }
  for (const std::string& k : info.collider_classes) out->add_collider_classes(k);
  for (const std::string& k : info.catalog_classes) out->add_catalog_classes(k);
  out->set_feature_samples(info.feature_samples);
  out->set_feature_up_axis(info.feature_up_axis);
  out->set_max_frames(info.max_frames);
  out->set_max_work(info.max_work);
  out->set_max_in_flight(info.max_in_flight);
  out->set_max_receive_bytes(info.max_receive_bytes);
  out->set_server_version(info.server_version);
  out->set_server_instance(info.server_instance);
  out->set_synthesis_in_flight(info.synthesis_in_flight);
}

absl::StatusOr<ServerInfo> DatabaseInfoFromProto(const pb::DatabaseInfo& m) {
  ServerInfo info;
  info.name = m.name();
  info.path = m.path();
  if (m.build_id().empty()) return Invalid("build_id", "missing");
  info.build_id = m.build_id();
  if (m.num_segments() < 0)
    return Invalid("num_segments", absl::StrCat(m.num_segments(), " is negative"));
  if (m.num_takes() < 0) return Invalid("num_takes", absl::StrCat(m.num_takes(), " is negative"));
  info.num_segments = m.num_segments();
  info.num_takes = m.num_takes();
  if (!std::isfinite(m.frame_time_s()) || m.frame_time_s() < 0 ||
      (m.num_takes() > 0 && m.frame_time_s() == 0)) {
    return Invalid("frame_time_s", absl::StrCat(m.frame_time_s(),
                                                " must be a finite number > 0 (0 without takes)"));
  }
  info.frame_time_s = m.frame_time_s();
  int64_t segments = 0;
  for (int i = 0; i < m.hands_size(); ++i) {
    const pb::HandInfo& h = m.hands(i);
    const std::string field = absl::StrCat("hands[", i, "]");
    HandSummary hs;
    FS_ASSIGN_OR_RETURN(hs.side, SideFromProto(h.side(), field + ".side"));
    for (const HandSummary& other : info.hands) {
      if (other.side == hs.side)
        return Invalid(field + ".side", absl::StrCat("a second ", h.side(), " hand"));
    }
    if (h.num_segments() < 0)
      return Invalid(field + ".num_segments", absl::StrCat(h.num_segments(), " is negative"));
    hs.num_segments = h.num_segments();
    segments += h.num_segments();
    if (h.joints_per_finger_size() != kNumFingers) {
      return Invalid(field + ".joints_per_finger",
                     absl::StrCat("needs 5 entries, got ", h.joints_per_finger_size()));
    }
    if (h.chain_lengths_m_size() != kNumFingers) {
      return Invalid(field + ".chain_lengths_m",
                     absl::StrCat("needs 5 entries, got ", h.chain_lengths_m_size()));
    }
    int joints = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      const int n = h.joints_per_finger(f);
      if (n < 0)
        return Invalid(absl::StrCat(field, ".joints_per_finger[", f, "]"),
                       absl::StrCat(n, " is negative"));
      const double length = h.chain_lengths_m(f);
      if (!std::isfinite(length) || length < 0) {
        return Invalid(absl::StrCat(field, ".chain_lengths_m[", f, "]"),
                       absl::StrCat(length, " must be a finite length ≥ 0"));
      }
      hs.joints_per_finger[f] = n;
      hs.chain_lengths_m[f] = length;
      joints += n;
    }
    if (h.num_joints() != joints) {
      return Invalid(field + ".num_joints",
                     absl::StrCat(h.num_joints(), ", but joints_per_finger add up to ", joints));
    }
    hs.num_joints = joints;
    if (h.rest_offsets_m_size() != 0 && h.rest_offsets_m_size() != 3 * joints) {
      return Invalid(field + ".rest_offsets_m",
                     absl::StrCat("needs 3 numbers per joint (", 3 * joints, ") or none, got ",
                                  h.rest_offsets_m_size()));
    }
    for (int k = 0; k < h.rest_offsets_m_size(); ++k) {
      if (!std::isfinite(h.rest_offsets_m(k)))
        return Invalid(absl::StrCat(field, ".rest_offsets_m[", k, "]"), "not a finite number");
    }
    for (int k = 0; k + 2 < h.rest_offsets_m_size(); k += 3) {
      hs.rest_offsets_m.emplace_back(h.rest_offsets_m(k), h.rest_offsets_m(k + 1),
                                     h.rest_offsets_m(k + 2));
    }
    hs.mirrored = h.mirrored();
    info.hands.push_back(hs);
  }
  if (segments > info.num_segments) {
    return Invalid("hands", absl::StrCat("their segments add up to ", segments,
                                         ", more than num_segments = ", info.num_segments));
  }
  for (int i = 0; i < m.collider_classes_size(); ++i) {
    if (m.collider_classes(i).empty())
      return Invalid(absl::StrCat("collider_classes[", i, "]"), "empty");
    info.collider_classes.push_back(m.collider_classes(i));
  }
  for (int i = 0; i < m.catalog_classes_size(); ++i) {
    if (m.catalog_classes(i).empty())
      return Invalid(absl::StrCat("catalog_classes[", i, "]"), "empty");
    info.catalog_classes.push_back(m.catalog_classes(i));
  }
  if (m.feature_samples() < 2) {
    return Invalid("feature_samples",
                   absl::StrCat(m.feature_samples(), " (missing?): a feature needs ≥ 2 samples"));
  }
  info.feature_samples = m.feature_samples();
  if (m.feature_up_axis() < 0 || m.feature_up_axis() > 2) {
    return Invalid("feature_up_axis",
                   absl::StrCat(m.feature_up_axis(), " is not 0 (x), 1 (y) or 2 (z)"));
  }
  info.feature_up_axis = m.feature_up_axis();
  auto limit = [](const char* field, int64_t v) -> absl::Status {
    if (v < 1) return Invalid(field, absl::StrCat(v, " (missing?): a limit is ≥ 1"));
    return absl::OkStatus();
  };
  FS_RETURN_IF_ERROR(limit("max_frames", m.max_frames()));
  FS_RETURN_IF_ERROR(limit("max_work", m.max_work()));
  FS_RETURN_IF_ERROR(limit("max_in_flight", m.max_in_flight()));
  FS_RETURN_IF_ERROR(limit("max_receive_bytes", m.max_receive_bytes()));
  info.max_frames = m.max_frames();
  info.max_work = m.max_work();
  info.max_in_flight = m.max_in_flight();
  info.max_receive_bytes = m.max_receive_bytes();
  info.server_version = m.server_version();
  info.server_instance = m.server_instance();
  if (m.synthesis_in_flight() < 0)
    return Invalid("synthesis_in_flight",
                   absl::StrCat(m.synthesis_in_flight(), ": a count is ≥ 0"));
  info.synthesis_in_flight = m.synthesis_in_flight();
  return info;
}

// --- QueryNearestSegments: request -------------------------------------------------------------

void SegmentQueryToProto(const SegmentQuery& query, pb::QueryNearestSegmentsRequest* out) {
  out->Clear();
  out->set_side(SideName(query.side));
  out->set_kind(query.kind == SegmentKind::kFree ? std::string("free") : query.collider_class);
  out->set_k(query.k);
  for (const WristTrajectory& t : query.trajectories) TrajectoryToProto(t, out->add_queries());
}

absl::StatusOr<SegmentQuery> SegmentQueryHeaderFromProto(const pb::QueryNearestSegmentsRequest& m,
                                                         const SegmentQueryLimits& limits) {
  SegmentQuery q;
  FS_ASSIGN_OR_RETURN(q.side, SideFromProto(m.side(), "side"));
  if (m.kind().empty()) return absl::InvalidArgumentError("kind: \"free\" or a collider class");
  q.kind = m.kind() == "free" ? SegmentKind::kFree : SegmentKind::kInteraction;
  if (q.kind == SegmentKind::kInteraction) q.collider_class = m.kind();
  if (m.k() < 1 || m.k() > limits.max_k) {
    return absl::InvalidArgumentError(
        absl::StrCat("k: ", m.k(), " must be in [1, ", limits.max_k, "]"));
  }
  q.k = m.k();
  if (m.queries_size() == 0) return absl::InvalidArgumentError("queries: none");
  if (m.queries_size() > limits.max_queries) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "queries: ", m.queries_size(), " trajectories, above the limit of ", limits.max_queries));
  }
  return q;
}

absl::StatusOr<WristTrajectory> QueryTrajectoryFromProto(const pb::QueryNearestSegmentsRequest& m,
                                                         int q, const SegmentQueryLimits& limits) {
  if (q < 0 || q >= m.queries_size()) {
    return Invalid("queries", absl::StrCat("no trajectory ", q, " of ", m.queries_size()));
  }
  return TrajectoryFromProto(m.queries(q), absl::StrCat("queries[", q, "]"), limits.max_frames);
}

absl::StatusOr<SegmentQuery> SegmentQueryFromProto(const pb::QueryNearestSegmentsRequest& m,
                                                   const SegmentQueryLimits& limits) {
  FS_ASSIGN_OR_RETURN(SegmentQuery q, SegmentQueryHeaderFromProto(m, limits));
  q.trajectories.reserve(m.queries_size());
  for (int i = 0; i < m.queries_size(); ++i) {
    FS_ASSIGN_OR_RETURN(WristTrajectory t, QueryTrajectoryFromProto(m, i, limits));
    q.trajectories.push_back(std::move(t));
  }
  return q;
}

// --- QueryNearestSegments: response ------------------------------------------------------------

absl::Status SearchResultToProto(const DatabaseSearchResult& result, int num_queries, int k,
                                 const DatabaseContents& contents,
                                 pb::QueryNearestSegmentsResponse* out) {
  out->Clear();
  const size_t n = static_cast<size_t>(std::max(num_queries, 0)) * std::max(k, 0);
  if (num_queries < 0 || k < 1 || result.segments.size() != n || result.sq_dists.size() != n) {
    return Internal(absl::StrCat("a search result of ", result.segments.size(), " ids and ",
                                 result.sq_dists.size(), " distances for ", num_queries,
                                 " queries × k = ", k));
  }
  for (int q = 0; q < num_queries; ++q) {
    pb::QueryResult* r = out->add_results();
    for (int i = 0; i < k; ++i) {
      const size_t at = static_cast<size_t>(q) * k + i;
      const int64_t id = result.segments[at];
      if (id < 0) continue;  // padding: the partition has fewer than k segments
      if (id >= contents.num_segments()) {
        return Internal(
            absl::StrCat("query ", q, ": segment id ", id, " of ", contents.num_segments()));
      }
      const DbSegment& seg = contents.segments[id];
      if (seg.take < 0 || seg.take >= static_cast<int>(contents.takes.size())) {
        return Internal(
            absl::StrCat("segment ", id, ": take ", seg.take, " of ", contents.takes.size()));
      }
      pb::SegmentMatch* m = r->add_matches();
      m->set_segment_id(static_cast<int>(id));
      m->set_distance(result.sq_dists[at]);
      m->set_take(contents.takes[seg.take].name);
      m->set_frame_begin(seg.frame_begin);
      m->set_frame_end(seg.frame_end);
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::vector<SegmentMatch>>> SearchResultFromProto(
    const pb::QueryNearestSegmentsResponse& msg, int num_queries, int k) {
  if (msg.results_size() != num_queries) {
    return Invalid("results",
                   absl::StrCat(msg.results_size(), " results for ", num_queries, " queries"));
  }
  std::vector<std::vector<SegmentMatch>> out(num_queries);
  for (int q = 0; q < num_queries; ++q) {
    const pb::QueryResult& r = msg.results(q);
    const std::string rf = absl::StrCat("results[", q, "].matches");
    if (r.matches_size() > k)
      return Invalid(rf, absl::StrCat(r.matches_size(), " matches, more than k = ", k));
    out[q].reserve(r.matches_size());
    for (int i = 0; i < r.matches_size(); ++i) {
      const pb::SegmentMatch& pm = r.matches(i);
      const std::string field = absl::StrCat(rf, "[", i, "]");
      SegmentMatch m;
      if (pm.segment_id() < 0)
        return Invalid(field + ".segment_id", absl::StrCat(pm.segment_id(), " is negative"));
      m.segment_id = pm.segment_id();
      if (!std::isfinite(pm.distance()) || pm.distance() < 0) {
        return Invalid(field + ".distance",
                       absl::StrCat(pm.distance(), " must be a finite squared distance ≥ 0"));
      }
      if (i > 0 && pm.distance() < out[q].back().distance) {
        return Invalid(field + ".distance",
                       absl::StrCat(pm.distance(), " after ", out[q].back().distance,
                                    ": matches come nearest first"));
      }
      m.distance = pm.distance();
      if (pm.take().empty()) return Invalid(field + ".take", "missing");
      m.take = pm.take();
      if (pm.frame_begin() < 0 || pm.frame_end() <= pm.frame_begin()) {
        return Invalid(field + ".frame_begin", absl::StrCat("frames [", pm.frame_begin(), ", ",
                                                            pm.frame_end(), ") are not a segment"));
      }
      m.frame_begin = pm.frame_begin();
      m.frame_end = pm.frame_end();
      out[q].push_back(std::move(m));
    }
  }
  return out;
}

DatabaseSearchResult PaddedSearchResult(const std::vector<std::vector<SegmentMatch>>& matches,
                                        int k) {
  DatabaseSearchResult r;
  r.segments.assign(matches.size() * k, -1);
  r.sq_dists.assign(matches.size() * k, std::numeric_limits<float>::infinity());
  for (size_t q = 0; q < matches.size(); ++q) {
    for (size_t i = 0; i < matches[q].size() && i < static_cast<size_t>(k); ++i) {
      r.segments[q * k + i] = matches[q][i].segment_id;
      r.sq_dists[q * k + i] = static_cast<float>(matches[q][i].distance);
    }
  }
  return r;
}

// --- Synthesize: request -----------------------------------------------------------------------

void SynthesizeRequestToProto(const Take& take, const synth::SynthesisOptions& options,
                              const synth::SynthesisOptions* base, const ResponseParts& parts,
                              pb::SynthesizeRequest* out) {
  out->Clear();
  TakeToProto(take, out->mutable_take());
  pb::SynthesisOptions o;
  SynthesisOptionsToProto(options, base, &o);
  if (o.ByteSizeLong() > 0) *out->mutable_options() = std::move(o);
  out->set_return_bvh(parts.bvh);
  out->set_skip_tracks(!parts.tracks);
  out->set_skip_channels(!parts.channels);
}

ResponseParts ResponsePartsFromProto(const pb::SynthesizeRequest& msg) {
  return ResponseParts{
      .tracks = !msg.skip_tracks(), .channels = !msg.skip_channels(), .bvh = msg.return_bvh()};
}

int64_t TakeSize::work() const {
  // Saturates: a request of ~600 MB of empty hands and colliders would overflow the product.
  const int64_t frames_hands = static_cast<int64_t>(std::max(0, num_frames)) * std::max(1, hands);
  const int64_t c = std::max(1, colliders);
  if (frames_hands > std::numeric_limits<int64_t>::max() / c) {
    return std::numeric_limits<int64_t>::max();
  }
  return frames_hands * c;
}

TakeSize TakeSizeOfProto(const pb::Take& t) {
  TakeSize size;
  for (const pb::Motion& m : t.motions()) {
    size.num_frames = std::max(size.num_frames, m.num_frames());
    for (const pb::Joint& j : m.skeleton().joints()) size.channels += j.channels_size();
  }
  for (const pb::ColliderSpec& c : t.colliders()) {
    if (c.pose().has_track()) {
      for (const pb::Joint& j : c.pose().track().motion().skeleton().joints())
        size.channels += j.channels_size();
    }
  }
  size.hands = t.hands_size();
  size.colliders = t.colliders_size();
  return size;
}

absl::Status SynthesisOptionsFromRequest(const pb::SynthesizeRequest& msg,
                                         synth::SynthesisOptions* options,
                                         GeometryOptions* geometry) {
  if (msg.has_options()) FS_RETURN_IF_ERROR(SynthesisOptionsFromProto(msg.options(), options));
  if (msg.options().has_collider_grid_cell_m()) {
    geometry->distance_grid = options->collider_grid_cell_m > 0;
    if (geometry->distance_grid) geometry->grid.cell_m = options->collider_grid_cell_m;
  }
  return absl::OkStatus();
}

// --- Synthesize: response ----------------------------------------------------------------------

absl::Status SynthesizeResponseToProto(const Take& take, const std::vector<Motion>& motions,
                                       const std::vector<SynthesizedHand>& hands,
                                       std::string report_json, const ResponseParts& parts,
                                       pb::SynthesizeResponse* out) {
  out->Clear();
  if (motions.size() != take.motions.size()) {
    return Internal(
        absl::StrCat(motions.size(), " output motions for the take's ", take.motions.size()));
  }
  for (size_t h = 0; h < hands.size() && parts.tracks; ++h) {
    const SynthesizedHand& sh = hands[h];
    if (sh.take_hand < 0 || sh.take_hand >= static_cast<int>(take.hands.size())) {
      return Internal(
          absl::StrCat("hand ", h, " is take hand ", sh.take_hand, " of ", take.hands.size()));
    }
    const TakeHand& th = take.hands[sh.take_hand];
    const Motion& m = motions[th.motion];
    for (int j : sh.joints) {
      if (j < 0 || j >= m.skeleton().num_joints()) {
        return Internal(absl::StrCat("hand ", h, ": joint ", j, " of ", m.skeleton().num_joints()));
      }
    }
    pb::FingerTrack* ft = out->add_tracks();
    ft->set_side(SideName(th.side));
    ft->set_motion(take.motions[th.motion].id);
    for (int j : sh.joints) ft->add_joints(m.skeleton().joint(j).name);
    ft->set_num_frames(m.num_frames());
    ft->mutable_rotations()->Reserve(4 * m.num_frames() * static_cast<int>(sh.joints.size()));
    for (int f = 0; f < m.num_frames(); ++f) {
      for (int j : sh.joints) {
        const Quat q = m.LocalRotation(f, j);
        ft->add_rotations(q.w());
        ft->add_rotations(q.x());
        ft->add_rotations(q.y());
        ft->add_rotations(q.z());
      }
    }
  }
  for (size_t i = 0; i < motions.size(); ++i) {
    pb::OutputMotion* om = out->add_motions();
    om->set_id(take.motions[i].id);
    if (parts.channels) {
      const Motion::ChannelMatrix& ch = motions[i].channels();
      om->mutable_channels()->Resize(static_cast<int>(ch.size()), 0.0);
      std::copy(ch.data(), ch.data() + ch.size(), om->mutable_channels()->mutable_data());
    }
    if (parts.bvh) om->set_bvh(FormatBvh(motions[i]));
  }
  out->set_report_json(std::move(report_json));
  return absl::OkStatus();
}

absl::Status OutputMotionsFromProto(const pb::SynthesizeResponse& msg, const Take& take,
                                    const ResponseParts& parts, std::vector<Motion>* motions,
                                    std::vector<std::string>* bvh) {
  motions->clear();
  for (const TakeMotion& tm : take.motions) motions->push_back(*tm.motion);
  bvh->assign(take.motions.size(), std::string());
  std::vector<bool> seen(take.motions.size(), false);
  for (int k = 0; k < msg.motions_size(); ++k) {
    const pb::OutputMotion& om = msg.motions(k);
    const std::string field = absl::StrCat("motions[", k, "]");
    const int i = FindMotion(take, om.id());
    if (i < 0) return Invalid(field + ".id", "'" + om.id() + "' is not a motion of the take");
    if (seen[i]) return Invalid(field + ".id", "'" + om.id() + "' used twice");
    seen[i] = true;
    Motion& out = (*motions)[i];
    if (om.channels_size() > 0 || parts.channels) {
      FS_RETURN_IF_ERROR(ChannelsFromProto(om.channels(), out.num_frames(), out.skeleton(),
                                           field + ".channels", &out.mutable_channels()));
    }
    if (parts.bvh && om.bvh().empty())
      return Invalid(field + ".bvh", "missing (the request asked for BVH)");
    (*bvh)[i] = om.bvh();
  }
  for (size_t i = 0; i < take.motions.size() && (parts.channels || parts.bvh); ++i) {
    if (!seen[i])
      return Invalid("motions", "no output for the take's motion '" + take.motions[i].id + "'");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<HandTrack>> HandTracksFromProto(const pb::SynthesizeResponse& msg,
                                                           const Take& take,
                                                           const ResponseParts& parts) {
  if (parts.tracks && msg.tracks_size() != static_cast<int>(take.hands.size())) {
    return Invalid("tracks", absl::StrCat(msg.tracks_size(), " tracks for the take's ",
                                          take.hands.size(), " hands"));
  }
  std::vector<HandTrack> tracks;
  std::set<Side> sides;
  for (int t = 0; t < msg.tracks_size(); ++t) {
    const pb::FingerTrack& ft = msg.tracks(t);
    const std::string field = absl::StrCat("tracks[", t, "]");
    HandTrack track;
    FS_ASSIGN_OR_RETURN(track.side, SideFromProto(ft.side(), field + ".side"));
    const TakeHand* hand = nullptr;
    for (const TakeHand& h : take.hands) {
      if (h.side == track.side) hand = &h;
    }
    if (hand == nullptr) return Invalid(field + ".side", "the take has no " + ft.side() + " hand");
    if (!sides.insert(track.side).second)
      return Invalid(field + ".side", "a second track of the " + ft.side() + " hand");
    track.motion = FindMotion(take, ft.motion());
    if (track.motion < 0)
      return Invalid(field + ".motion", "'" + ft.motion() + "' is not a motion of the take");
    if (track.motion != hand->motion) {
      return Invalid(field + ".motion", "the " + ft.side() + " hand lives in '" +
                                            take.motions[hand->motion].id + "', not '" +
                                            ft.motion() + "'");
    }
    const Motion& m = *take.motions[track.motion].motion;
    if (ft.joints_size() == 0) return Invalid(field + ".joints", "none");
    for (int j = 0; j < ft.joints_size(); ++j) {
      const int index = m.skeleton().Find(ft.joints(j));
      if (index < 0) {
        return Invalid(absl::StrCat(field, ".joints[", j, "]"),
                       "no joint '" + ft.joints(j) + "' in motion '" + ft.motion() + "'");
      }
      track.joints.push_back(ft.joints(j));
      track.joint_indices.push_back(index);
    }
    if (ft.num_frames() != m.num_frames()) {
      return Invalid(field + ".num_frames",
                     absl::StrCat(ft.num_frames(), ", the motion has ", m.num_frames()));
    }
    track.num_frames = ft.num_frames();
    const int joints = ft.joints_size();
    const int64_t expected = int64_t{4} * track.num_frames * joints;
    if (ft.rotations_size() != expected) {
      return Invalid(
          field + ".rotations",
          absl::StrCat("has ", ft.rotations_size(), " values, expected ", track.num_frames,
                       " frames × ", joints, " joints × 4 = ", expected));
    }
    track.rotations.resize(static_cast<size_t>(track.num_frames) * joints);
    for (int f = 0; f < track.num_frames; ++f) {
      for (int j = 0; j < joints; ++j) {
        const size_t at = static_cast<size_t>(f) * joints + j;
        const double* v = ft.rotations().data() + 4 * at;
        const Quat q(v[0], v[1], v[2], v[3]);
        if (!std::isfinite(q.norm()) || std::abs(q.norm() - 1) > 1e-6) {
          return Invalid(field + ".rotations", absl::StrCat("frame ", f, ", joint '", ft.joints(j),
                                                            "' is not a unit quaternion"));
        }
        track.rotations[at] = q;
      }
    }
    tracks.push_back(std::move(track));
  }
  return tracks;
}

absl::StatusOr<SynthesisOutput> SynthesizeResponseFromProto(const pb::SynthesizeResponse& msg,
                                                            const Take& take,
                                                            const ResponseParts& parts) {
  SynthesisOutput out;
  FS_RETURN_IF_ERROR(OutputMotionsFromProto(msg, take, parts, &out.motions, &out.bvh));
  FS_ASSIGN_OR_RETURN(out.tracks, HandTracksFromProto(msg, take, parts));
  if (!nlohmann::json::accept(msg.report_json())) {
    return Invalid("report_json", msg.report_json().empty() ? "missing" : "not a JSON text");
  }
  out.report_json = msg.report_json();
  return out;
}

// --- SynthesizeStream --------------------------------------------------------------------------

void ProgressToProto(std::string_view stage, double fraction, pb::SynthesizeStreamMessage* out) {
  out->Clear();
  out->mutable_progress()->set_stage(std::string(stage));
  out->mutable_progress()->set_fraction(fraction);
}

absl::StatusOr<StreamProgress> ProgressFromProto(const pb::Progress& msg) {
  if (msg.stage().empty()) return Invalid("progress.stage", "missing");
  if (!(msg.fraction() >= 0 && msg.fraction() <= 1)) {
    return Invalid("progress.fraction", absl::StrCat(msg.fraction(), " is not in [0, 1]"));
  }
  return StreamProgress{msg.stage(), msg.fraction()};
}

int ResultChunkCount(size_t data_bytes, size_t chunk_bytes) {
  const size_t chunk = std::max<size_t>(chunk_bytes, 1);
  return std::max(static_cast<int>((data_bytes + chunk - 1) / chunk), 1);
}

void ResultChunkToProto(const std::string& data, size_t chunk_bytes, int index,
                        pb::SynthesizeStreamMessage* out) {
  const size_t chunk = std::max<size_t>(chunk_bytes, 1);
  const size_t begin = std::min(static_cast<size_t>(index) * chunk, data.size());
  out->Clear();
  out->mutable_chunk()->set_index(index);
  out->mutable_chunk()->set_count(ResultChunkCount(data.size(), chunk));
  out->mutable_chunk()->set_data(data.substr(begin, chunk));
}

absl::Status ResultAssembler::Add(const pb::ResultChunk& chunk) {
  if (chunk.index() != next_) {
    return absl::DataLossError(absl::StrCat("chunk ", chunk.index(), " arrived, expected ", next_));
  }
  if (chunk.count() < 1 || (expected_ >= 0 && chunk.count() != expected_)) {
    return absl::DataLossError(
        absl::StrCat("chunk ", chunk.index(), " announces ", chunk.count(), " chunks",
                     expected_ >= 0 ? absl::StrCat(", the first ", expected_) : ""));
  }
  expected_ = chunk.count();
  data_ += chunk.data();
  ++next_;
  return absl::OkStatus();
}

absl::Status ResultAssembler::Finish(pb::SynthesizeResponse* out) const {
  if (expected_ < 0 || next_ != expected_) {
    return absl::DataLossError(absl::StrCat("received ", next_, " of ", expected_, " chunks"));
  }
  if (!out->ParseFromString(data_)) return absl::DataLossError("result does not parse");
  return absl::OkStatus();
}

// ---- FindHands ----------------------------------------------------------------------------------

void FindHandsQueryToProto(const FindHandsQuery& query, pb::FindHandsRequest* out) {
  out->Clear();
  SkeletonToProto(query.skeleton, out->mutable_skeleton());
  if (query.hand_side) out->set_hand_side(SideName(*query.hand_side));
  out->set_graft(query.graft);
  if (query.graft_options.hand_length_m) {
    out->set_hand_length_m(*query.graft_options.hand_length_m);
  }
  if (query.palm_normals[0]) Vec3ToProto(*query.palm_normals[0], out->mutable_left_palm_normal());
  if (query.palm_normals[1]) Vec3ToProto(*query.palm_normals[1], out->mutable_right_palm_normal());
}

absl::StatusOr<FindHandsQuery> FindHandsQueryFromProto(const pb::FindHandsRequest& msg,
                                                       const TakeLimits& limits) {
  FindHandsQuery q;
  FS_ASSIGN_OR_RETURN(q.skeleton, SkeletonFromProto(msg.skeleton(), "skeleton", limits));
  if (!msg.hand_side().empty()) {
    FS_ASSIGN_OR_RETURN(q.hand_side, SideFromProto(msg.hand_side(), "hand_side"));
  }
  q.graft = msg.graft();
  if (msg.has_hand_length_m()) {
    if (!(msg.hand_length_m() > 0) || !std::isfinite(msg.hand_length_m())) {
      return absl::InvalidArgumentError("hand_length_m: must be a finite number > 0");
    }
    q.graft_options.hand_length_m = msg.hand_length_m();
  }
  const pb::Vec3* normals[2] = {msg.has_left_palm_normal() ? &msg.left_palm_normal() : nullptr,
                                msg.has_right_palm_normal() ? &msg.right_palm_normal() : nullptr};
  for (int s = 0; s < 2; ++s) {
    if (normals[s] == nullptr) continue;
    const std::string field = s == 0 ? "left_palm_normal" : "right_palm_normal";
    FS_ASSIGN_OR_RETURN(const Vec3 n, Vec3FromProto(*normals[s], field));
    if (!(n.norm() > 0)) return absl::InvalidArgumentError(field + ": must be non-zero");
    q.palm_normals[s] = n.normalized();
  }
  return q;
}

absl::Status FindHandsToProto(const FindHandsQuery& query,
                              const std::array<std::optional<HandRig>, 2>& rigs,
                              const std::string& source, pb::FindHandsResponse* out) {
  out->Clear();
  // Without grafting, no rig: PlanHands then refuses wrists without fingers, naming them.
  const std::array<std::optional<HandRig>, 2> none;
  FS_ASSIGN_OR_RETURN(const HandPlan plan,
                      PlanHands(query.skeleton, query.hand_side, query.graft ? rigs : none, source,
                                query.graft ? "the database has no hand of that side"
                                            : "FindHandsRequest.graft, `fingersynth hands "
                                              "--graft`, grafts the database's hand"));
  for (size_t i = 0; i < plan.found.size(); ++i) {
    const HandSearch& h = plan.found[i];
    pb::FoundHand* f = out->add_hands();
    HandMapToProto(h.map, h.side, "", f->mutable_hand());
    f->set_rule(h.rule);
    f->set_note(plan.notes[i]);
  }
  // The rest pose: one frame of zeros (GraftHand reads offsets only and adds constant channels).
  Motion rest(query.skeleton, 1.0, Motion::ChannelMatrix::Zero(1, query.skeleton.num_channels()));
  FS_ASSIGN_OR_RETURN(const GraftedHands grafted,
                      GraftPlannedHands(std::move(rest), plan, rigs, query.graft_options,
                                        query.palm_normals, source));
  const Skeleton& sk = grafted.motion.skeleton();
  for (size_t i = 0; i < grafted.maps.size(); ++i) {
    const HandMap& map = grafted.maps[i];
    pb::FoundHand* f = out->add_hands();
    HandMapToProto(map, map.side, "", f->mutable_hand());
    f->set_rule("graft");
    f->set_note(grafted.notes[i]);
    const int frame = sk.Find(map.wrist);
    if (frame < 0) return absl::InternalError("the grafted hand's frame joint is missing");
    const Quat q = grafted.motion.LocalRotation(0, frame);
    for (double c : {q.w(), q.x(), q.y(), q.z()}) f->add_frame_rotation(c);
  }
  // The joints each graft added: those after the original skeleton's, in order, by hand.
  for (int j = query.skeleton.num_joints(); j < sk.num_joints(); ++j) {
    for (int k = 0; k < out->hands_size(); ++k) {
      pb::FoundHand* f = out->mutable_hands(k);
      if (f->rule() != "graft") continue;
      const int frame = sk.Find(f->hand().wrist());
      int a = j;
      while (a >= 0 && a != frame) a = sk.joint(a).parent;
      if (a == frame) f->add_added(sk.joint(j).name);
    }
  }
  SkeletonToProto(sk, out->mutable_skeleton());
  return absl::OkStatus();
}

}  // namespace fingersynth::proto
