#include "synth/frame_stage.h"

#include <algorithm>
#include <array>
#include <optional>

#include "absl/strings/str_cat.h"
#include "core/check.h"
#include "index/features.h"
#include "index/knn_index.h"
#include "synth/workspace.h"

namespace fingersynth::synth {

void FramePoseFeature(const Vec3& wrist_position, const Quat& wrist_rotation, double w_p,
                      double w_r, float* out) {
  const Eigen::Matrix3d rt = wrist_rotation.normalized().toRotationMatrix().transpose();
  const Vec3 p = -(rt * wrist_position);
  for (int i = 0; i < 3; ++i) out[i] = static_cast<float>(w_p * p[i]);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[3 + 3 * r + c] = static_cast<float>(w_r * rt(r, c));
  }
}

namespace {

constexpr int kDim = kFramePoseFeatureDim;

}  // namespace

// The database frames of one group as an exact kNN index over their pose features (the kd-tree
// with the scan's results: index/knn_nanoflann.h).
struct FrameIndex {
  std::vector<int> frames;  // index row → database frame
  std::optional<KnnIndex> index;
};

namespace {

// Frame groups: every free frame, every interaction frame, or (c ≥ 0) the interaction frames of
// collider class c.
constexpr int kFreeFrames = -1;
constexpr int kInteractionFrames = -2;

absl::StatusOr<FrameIndex> BuildFrameIndex(const Database& database, const DbHand& dh, int group) {
  const DatabaseContents& db = database.contents();
  const double w_p = db.features.position_weight, w_r = db.features.rotation_weight;
  FrameIndex out;
  std::vector<float> data;
  float feature[kDim];
  for (int f = 0; f < dh.num_frames(); ++f) {
    const int seg = dh.frame_segment[f];
    FS_DCHECK(seg >= 0 && seg < db.num_segments());
    const DbSegment& s = db.segments[seg];
    const bool in = group == kFreeFrames          ? !s.interaction()
                    : group == kInteractionFrames ? s.interaction()
                                                  : s.interaction() && s.class_id == group;
    if (!in) continue;
    const float* p = &dh.wrist_position[static_cast<size_t>(f) * 3];
    const float* q = &dh.wrist_rotation[static_cast<size_t>(f) * 4];
    FramePoseFeature(Vec3(p[0], p[1], p[2]), Quat(q[0], q[1], q[2], q[3]), w_p, w_r, feature);
    out.frames.push_back(f);
    data.insert(data.end(), feature, feature + kDim);
  }
  const int n = static_cast<int>(out.frames.size());
  if (n == 0) return out;
  KnnParams exact;
  exact.backend = KnnParams::kExactKdTree;
  FS_ASSIGN_OR_RETURN(KnnIndex index, KnnIndex::Build(std::move(data), n, kDim, exact));
  out.index = std::move(index);
  return out;
}

// The catalog index of an interaction segment's collider class (-1: none, or not in the catalog).
int SegmentClass(const HandContext& ctx, const Segment& seg) {
  if (!seg.interaction()) return -1;
  const std::string& name = ctx.input.colliders[seg.collider].class_name;
  const DatabaseContents& db = ctx.database.contents();
  for (size_t k = 0; k < db.classes.size(); ++k) {
    if (db.classes[k].name == name) return static_cast<int>(k);
  }
  return -1;
}

}  // namespace

FrameIndexCache::FrameIndexCache() = default;
FrameIndexCache::~FrameIndexCache() = default;

absl::StatusOr<const FrameIndex*> FrameIndexCache::Get(const Database& db, const DbHand& hand,
                                                       int group) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto key = std::make_pair(&hand, group);
  auto it = built_.find(key);
  if (it != built_.end()) return it->second.get();
  FS_ASSIGN_OR_RETURN(FrameIndex built, BuildFrameIndex(db, hand, group));
  auto& slot = built_[key];
  slot = std::make_unique<FrameIndex>(std::move(built));
  return slot.get();
}

absl::Status FrameIndexCache::BuildAll(const Database& db) const {
  for (const DbHand& hand : db.contents().hands) {
    if (!hand.present) continue;
    for (int group = kInteractionFrames; group < static_cast<int>(db.contents().classes.size());
         ++group) {
      FS_RETURN_IF_ERROR(Get(db, hand, group).status());
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<CombinedMotion> NearestFrames(const HandContext& ctx, const InputSegments& segments,
                                             Workspace* ws) {
  const DbHand& dh = ctx.db_hand;
  const DatabaseContents& db = ctx.database.contents();
  const int J = ctx.num_joints;
  const double w_p = db.features.position_weight, w_r = db.features.rotation_weight;
  const double blend = ctx.options.nearest_frame_blend;
  CombinedMotion out;
  out.track.frames = ctx.input.num_frames();
  out.track.joints = J;
  out.track.q.resize(static_cast<size_t>(out.track.frames) * J);
  const bool by_class = !ctx.options.nearest_frame_any_class;
  FrameIndexCache local;  // a context made by hand has no cache: indexes for this call only
  const FrameIndexCache& cache = ctx.frame_indexes != nullptr ? *ctx.frame_indexes : local;
  std::vector<float>& queries = ws->frame_queries;
  std::vector<int64_t>& ids = ws->frame_ids;
  std::vector<float>& dists = ws->frame_dists;
  std::vector<Eigen::Vector4d>& sum = ws->quat_sum;
  std::vector<int> searched;
  const int step =
      std::max(1, static_cast<int>(std::lround(ctx.options.nearest_frame_step_s / ctx.dt)));
  for (const Segment& seg : segments.segments) {
    FS_RETURN_IF_ERROR(ctx.Stop("nearest frames"));
    // The segment's kind, else the other one when the database has no frames of it.
    int kind = seg.interaction() ? 1 : 0;
    FS_ASSIGN_OR_RETURN(
        const FrameIndex* fi,
        cache.Get(ctx.database, ctx.db_hand, kind == 1 ? kInteractionFrames : kFreeFrames));
    if (!fi->index) {
      kind = 1 - kind;
      FS_ASSIGN_OR_RETURN(
          fi, cache.Get(ctx.database, ctx.db_hand, kind == 1 ? kInteractionFrames : kFreeFrames));
    }
    const int collider = kind == 1 ? seg.collider : -1;
    const int n = seg.length();
    // An interaction segment searches the frames of its own collider class when the database
    // holds some, else every interaction frame.
    const int cls = kind == 1 && by_class ? SegmentClass(ctx, seg) : -1;
    if (cls >= 0) {
      FS_ASSIGN_OR_RETURN(const FrameIndex* of_class, cache.Get(ctx.database, ctx.db_hand, cls));
      if (of_class->index) fi = of_class;
    }
    if (!fi->index) {  // an empty database hand: the mean pose
      for (int t = seg.begin; t < seg.end; ++t)
        std::copy(ctx.mean_pose.begin(), ctx.mean_pose.end(), out.track.Frame(t));
      continue;
    }
    const WristTrajectory traj = SegmentWristTrajectory(ctx.input, ctx.hand, collider, seg.begin,
                                                        seg.end, db.features.up_axis);
    // The frames searched: every `step`-th of the segment and its last; the others slerp between
    // their searched neighbours.
    searched.clear();
    for (int i = 0; i < n; i += step) searched.push_back(i);
    if (searched.back() != n - 1) searched.push_back(n - 1);
    const int m = static_cast<int>(searched.size());
    queries.resize(static_cast<size_t>(m) * kDim);
    for (int s = 0; s < m; ++s) {
      const int i = searched[s];
      FramePoseFeature(traj.positions[i], traj.rotations[i], w_p, w_r, &queries[s * kDim]);
    }
    const int k = std::min<int>(ctx.options.nearest_frame_k, static_cast<int>(fi->frames.size()));
    FS_RETURN_IF_ERROR(fi->index->Search(queries.data(), m, kDim, k, &ids, &dists));
    sum.resize(J);
    for (int s = 0; s < m; ++s) {
      Quat* q = out.track.Frame(seg.begin + searched[s]);
      for (int j = 0; j < J; ++j) sum[j].setZero();
      for (int r = 0; r < k; ++r) {
        const int64_t row = ids[static_cast<size_t>(s) * k + r];
        FS_DCHECK(row >= 0 && row < static_cast<int64_t>(fi->frames.size()));
        const int frame = fi->frames[row];
        const float* rot = &dh.rotations[static_cast<size_t>(frame) * J * 4];
        for (int j = 0; j < J; ++j) {
          Eigen::Vector4d v(rot[4 * j + 1], rot[4 * j + 2], rot[4 * j + 3], rot[4 * j]);  // x y z w
          if (r > 0 && v.dot(sum[j]) < 0) v = -v;  // one hemisphere (the first neighbour's)
          sum[j] += v;
        }
      }
      for (int j = 0; j < J; ++j) {
        Quat avg;
        avg.coeffs() = sum[j].normalized();
        q[j] = avg.slerp(blend, SameHemisphere(ctx.mean_pose[j], avg));
      }
    }
    for (int s = 0; s + 1 < m; ++s) {
      const int a = searched[s], b = searched[s + 1];
      const Quat* qa = out.track.Frame(seg.begin + a);
      const Quat* qb = out.track.Frame(seg.begin + b);
      for (int i = a + 1; i < b; ++i) {
        Quat* q = out.track.Frame(seg.begin + i);
        const double u = static_cast<double>(i - a) / (b - a);
        for (int j = 0; j < J; ++j) q[j] = qa[j].slerp(u, SameHemisphere(qb[j], qa[j]));
      }
    }
  }
  return out;
}

}  // namespace fingersynth::synth
