// The demo capture: a deterministic, procedural capture session standing in for the paper's
// database.
//
// An actor (democap/rig.h) at a counter reaches for, grasps, lifts, places and releases objects of
// six classes (mug, cup, bottle, ball, box, can; two sizes each) standing on the counter; scratches
// and touches the head (a head collider attached to the Head joint); rests and taps the hand on the
// counter; claps (each hand's palm is a collider attached to that hand, for the other one); and
// gestures freely. Arms are posed by analytic IK along minimum-jerk wrist paths; fingers pre-shape
// during the approach and close onto the real geometry until they touch it (democap/hand_shape.h),
// hold, and release. Every frame is checked: no finger capsule penetrates any collider by more than
// SessionOptions::penetration_tolerance_m.
//
// Output folder:
//   meshes/*.obj                 collider meshes (metres)
//   takes/NNN_<activity>.bvh     full-body motion, 120 fps, Mixamo names, centimetres
//   takes/NNN_<activity>_<object>.bvh   object tracks (root-only BVH, centimetres)
//   takes/NNN_<activity>.take.json      take description (schemas/take.schema.json)
//   manifest.json                the session: takes with their split, the collider-class catalog
// The same seed gives byte-identical files.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "core/status.h"

namespace fingersynth::democap {

struct SessionOptions {
  int takes = 135;              // number of takes; ≥ 1
  uint64_t seed = 1;            // everything random derives from it
  double eval_fraction = 0.1;   // fraction of takes marked "eval" (held out), [0, 1)
  double min_duration_s = 3.0;  // take length range, seconds
  double max_duration_s = 10.0;
  double fps = 120.0;  // frames per second; > 0
  int threads = 2;     // takes generated in parallel; ≥ 1 (output does not depend on it)
  double penetration_tolerance_m =
      0.0005;  // ground-truth fingers penetrate no collider by more than this
  absl::Status Validate() const;
};

struct SessionSummary {
  int takes = 0;
  long frames = 0;
  int eval_takes = 0;
  double max_penetration_m = 0;  // over every finger capsule, collider and frame
  std::vector<std::pair<std::string, double>> penetration_by_take;  // take name → its max (metres)
};

// Writes a whole session into out_dir (created if needed). progress(done, total) after each take.
absl::StatusOr<SessionSummary> GenerateSession(const std::string& out_dir,
                                               const SessionOptions& options,
                                               const std::function<void(int, int)>& progress = {});

}  // namespace fingersynth::democap
