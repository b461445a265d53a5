// Retargeting finger motion between two hand rigs on the same body (issue 15, item 2): another
// skeleton's bone lengths, joints per chain (3 or 4 thumb joints, metacarpal joints), rest
// directions.
//
// The source and the target hand are the two HandModels of two motions of the same frames whose
// wrists move together: in synthesis the source is the database's rig grafted onto the take's own
// wrist (core/graft.h, oriented and scaled by the take's own hand: MeasureHand), the target the
// take's hand. Per frame and finger:
// 1. Correspondence from the tip: the target chain's last joint takes the source's last, and so
//    on toward the base. A target joint with no source joint (a metacarpal, a split thumb CMC)
//    swings its bone from its rest direction to aim at the source's next matched joint, so the
//    matched bones after it start where the source's do (a rest rotation would keep the rig's
//    rest-pose oddities: ManipNet's thumb CMC is about 90° from every captured pose at rest);
//    source joints with none (the same, the other way) pass their rotation on through the
//    absolute directions of step 2.
// 2. Direction transfer, rest-pose aligned: a matched target bone gets the source bone's rotation
//    away from its rest in the world, D = Q · B_s⁻¹ (Q the source joint's world rotation, B_s its
//    chain base's), applied after C, the shortest rotation taking the target bone's rest direction
//    onto the source bone's: T = D · C · B_t. So each matched target bone points where its source
//    bone points, with the source's twist about it; rest orientations and joint axes of either rig
//    do not matter (BVH's rest is zero rotation, so every joint's rest frame is its chain base's).
// 3. Fingertip pass: inverse kinematics (core/ik.h, the target's joint limits) moves the target's
//    fingertip a fraction tip_weight of the way to the source's fingertip in the world. Bone
//    proportions differ, so directions alone leave the tips apart; the tips are what touches the
//    object, and with the source grafted at the take's own hand size the world positions are
//    meaningful for the target.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/hand_model.h"
#include "core/ik.h"
#include "core/motion.h"

namespace fingersynth {

struct RetargetOptions {
  // How far the fingertip pass moves the target's fingertip toward the source's: 0 = directions
  // only, 1 = onto it where the target's limits reach. In [0, 1].
  double tip_weight = 1.0;
  // The fingertip pass skips fingers whose tip is already this close (metres); > 0.
  double tip_tolerance_m = 1e-4;
  // Iterations and restarts of the fingertip pass. Restarts cost most where a target is just out
  // of reach, as many are between two rigs (3 restarts take 2.1× the time of none there: bench/
  // core_benchmark BM_RetargetFrame), and they find the reachable ones exactly: without them the
  // ManipNet ↔ jesse_dance round trip moves the fingertips 1.92 % of the hand on average instead
  // of 1.31 % (3.5 % instead of 2.4 % for ManipNet's left hand).
  IkOptions ik;
  absl::Status Validate() const;
};

// What one transfer did, summed over frames and fingers.
struct RetargetStats {
  int finger_frames = 0;      // (frame, finger) pairs transferred
  int tip_solves = 0;         // of them, the fingertip pass moved
  double mean_tip_gap_m = 0;  // fingertip distance target → source after the transfer, mean
  double max_tip_gap_m = 0;
};

class HandRetarget {
 public:
  // Both models must have the same geometric side (core/hand_map.h ResolvedHand::geometric_side);
  // the retargeter keeps pointers to them.
  static absl::StatusOr<HandRetarget> Create(const HandModel* source, const HandModel* target,
                                             const RetargetOptions& options = {});

  // One frame: the target's finger local rotations (its chains thumb … pinky, base → last) from
  // the source's world transforms (every joint) and the target's (only the wrist, the chain bases
  // and their parents are read: the target's own finger channels do not matter).
  void TransferFrame(const std::vector<Iso3>& source_globals,
                     const std::vector<Iso3>& target_globals, std::vector<Quat>* out,
                     RetargetStats* stats = nullptr) const;

  // Every frame of `source` into the finger channels of `target` (the same number of frames);
  // every other channel of the target is unchanged.
  absl::StatusOr<RetargetStats> Transfer(const Motion& source, Motion* target) const;

  // Per finger and target chain joint: its source chain joint (-1: none; step 1).
  const std::array<std::vector<int>, kNumFingers>& correspondence() const { return match_; }

 private:
  HandRetarget() = default;
  const HandModel* source_ = nullptr;
  const HandModel* target_ = nullptr;
  RetargetOptions options_;
  std::array<std::vector<int>, kNumFingers> match_;
  // Bone directions in each chain's base frame at rest (joint i → i+1, the last → the fingertip).
  std::array<std::vector<Vec3>, kNumFingers> source_bone_, target_bone_;
};

// The fingertips of a hand in its wrist's frame divided by its hand length (core/graft.h
// MeasureHand): the rig-independent description of a pose that cross-rig evaluation compares.
std::array<Vec3, kNumFingers> NormalizedFingertips(const HandModel& model,
                                                   const std::vector<Iso3>& globals,
                                                   double hand_length_m);

}  // namespace fingersynth
