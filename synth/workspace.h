// Per-call scratch of the engine (Pinocchio's Model/Data split: the Synthesizer and its Database
// are the immutable model, a Workspace the per-call data). Every buffer a stage needs more than
// once lives here and keeps its capacity between hands and between calls, so that a run on a
// reused workspace allocates little. A Workspace serves one run at a time; the service keeps one
// per worker thread (WorkspacePool). Nothing in it carries meaning from one call to the next.
#pragma once

#include <array>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

#include "core/correction.h"
#include "index/database.h"
#include "index/features.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

// Step 7's per-frame view of the input, computed once for all its passes: can any finger reach a
// collider (frames where none can are skipped), and for those frames the placed colliders and each
// finger's chain base.
struct FrameGeometry {
  std::vector<char> reachable;
  std::vector<std::vector<PlacedCollider>> colliders;
  std::vector<std::array<Iso3, kNumFingers>> bases;
};

struct Workspace {
  // Step 3.
  DatabaseSearchResult found;
  WristTrajectory candidate_trajectory;
  std::vector<std::pair<double, int>> ranked;
  std::vector<PlacedCollider> placed;
  std::vector<std::pair<std::vector<PlacedCollider>, std::vector<Iso3>>> probe_frames;
  std::vector<int> probe_at;
  std::vector<std::pair<std::vector<PlacedCollider>, std::vector<Iso3>>> correction_frames;
  std::vector<int> correction_at;
  std::vector<int> sensor_at;        // the geometry term's sampled frames of the segment
  std::vector<float> input_sensors;  // … and the input's contact sensors there
  // Steps 3 and 6: warped candidate rotations, their quaternion sums, the averaged candidates.
  std::vector<Quat> warped;
  std::vector<Eigen::Vector4d> quat_sum;
  std::vector<int> others;
  // The nearest_frame baseline's queries and their neighbours.
  std::vector<float> frame_queries, frame_dists;
  std::vector<int64_t> frame_ids;
  // Step 7.
  FrameGeometry frames;
  Track smoothed;
  std::vector<Quat> finger, finger_start, joint_track;
  FingerCorrection finger_fc, finger_alt_fc;  // CorrectFinger's results, capacity kept
  std::vector<Vec3> spread_delta, spread_out;
  std::vector<double> depth_scratch, depth_verify;
  std::vector<char> near;
  std::vector<Iso3> globals;
};

// Workspaces for concurrent callers: Acquire() hands out an idle one (or a new one), and the
// returned handle gives it back when it goes out of scope. Thread-safe.
class WorkspacePool {
 public:
  class Handle {
   public:
    Handle(WorkspacePool* pool, std::unique_ptr<Workspace> ws) : pool_(pool), ws_(std::move(ws)) {}
    Handle(Handle&&) = default;
    ~Handle();
    Workspace* get() const { return ws_.get(); }

   private:
    WorkspacePool* pool_;
    std::unique_ptr<Workspace> ws_;
  };
  Handle Acquire();
  size_t idle() const;

 private:
  mutable std::mutex mu_;
  std::vector<std::unique_ptr<Workspace>> idle_;
};

}  // namespace fingersynth::synth
