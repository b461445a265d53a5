// The kinematic and collision model of one hand of one skeleton: finger chains for IK (with joint
// limits) and a capsule per finger bone for collision queries.
//
// Built once per (skeleton, hand map) and then immutable. Bones: for a chain j0 … j(n−1), bone i
// runs from joint i to joint i+1, and the last bone from j(n−1) to the fingertip. The fingertip is
// the tip joint, else the End Site when its offset is non-zero, else an extrapolation of
// tip_length_ratio × the last bone along it (ManipNet's End Sites are zero), or tip_length_m when
// that is set.
//
// Joint-limit axes come from the rest pose (all rotation channels zero, which for the rigs we
// support is a flat hand): the palm side s (from the wrist, finger bases and the hand's side), the
// bone direction d, the flexion axis d × s (positive flexion curls toward the palm), abduction
// about ±s (positive abduction moves the bone toward the little finger on either hand), twist about
// d. The thumb bends toward the palm and across it; its flexion direction is s turned toward the
// little finger by thumb_flexion_turn_deg.
#pragma once

#include <array>
#include <vector>

#include "core/hand_map.h"
#include "core/ik.h"
#include "core/motion.h"
#include "core/status.h"

namespace fingersynth {

struct HandModelOptions {
  // Capsule radii per finger (thumb … pinky), from the finger's base bone outward, metres. A chain
  // longer than its list uses the last value. Defaults: an adult hand (finger widths 14–22 mm).
  std::array<std::vector<double>, kNumFingers> radii_m = {{{0.011, 0.0105, 0.0095, 0.0085},
                                                           {0.0095, 0.0085, 0.0075},
                                                           {0.0095, 0.0085, 0.0075},
                                                           {0.009, 0.008, 0.007},
                                                           {0.008, 0.007, 0.0065}}};
  // Scales every radius (e.g. for a child's hand or a stylised rig). > 0.
  double radius_scale = 1.0;
  // Fingertip length where no tip joint or End Site gives it, as a fraction of the last bone. > 0.
  double tip_length_ratio = 0.75;
  // If > 0, overrides tip_length_ratio with an absolute length (metres).
  double tip_length_m = 0.0;
  // Joint limits in degrees (relative to the rest pose). MCP: two-axis; PIP/DIP: hinge. Thumb: CMC
  // joints two-axis, the last two hinges.
  double mcp_flex_min_deg = -30, mcp_flex_max_deg = 100, mcp_abd_deg = 30;
  double pip_flex_min_deg = -10, pip_flex_max_deg = 120;
  double dip_flex_min_deg = -20, dip_flex_max_deg = 100;
  double thumb_cmc_flex_min_deg = -45, thumb_cmc_flex_max_deg = 70, thumb_cmc_abd_deg = 60;
  double thumb_mcp_flex_min_deg = -20, thumb_mcp_flex_max_deg = 90;
  double thumb_ip_flex_min_deg = -30, thumb_ip_flex_max_deg = 100;
  double thumb_flexion_turn_deg = 45;

  absl::Status Validate() const;
};

struct Capsule {
  Vec3 a = Vec3::Zero(), b = Vec3::Zero();  // world, metres
  double radius = 0;
  int finger = 0, bone = 0;
};

class HandModel {
 public:
  static absl::StatusOr<HandModel> Build(const Skeleton& skeleton, const ResolvedHand& hand,
                                         const HandModelOptions& options = {});

  const ResolvedHand& hand() const { return hand_; }
  Side side() const { return hand_.side; }
  const FingerChainModel& chain(int finger) const { return chains_[finger]; }
  // Joint indices of a finger chain, base → last.
  const std::vector<int>& joints(int finger) const { return hand_.fingers[finger]; }
  double radius(int finger, int bone) const { return radii_[finger][bone]; }
  int num_bones(int finger) const { return static_cast<int>(radii_[finger].size()); }
  int num_capsules() const;

  // World transform of a finger chain's base frame (the parent of its first joint) at a frame.
  Iso3 ChainBase(const std::vector<Iso3>& globals, int finger) const;
  // Local rotations of a finger's joints at a frame.
  std::vector<Quat> ChainRotations(const Motion& motion, int frame, int finger) const;
  // Joint positions and fingertip of a finger (n + 1 points) from global transforms.
  std::vector<Vec3> FingerPoints(const std::vector<Iso3>& globals, int finger) const;
  // The same into *out (cleared first), reusing its capacity.
  void FingerPoints(const std::vector<Iso3>& globals, int finger, std::vector<Vec3>* out) const;
  // All bone capsules (appended to out, which is cleared first).
  void Capsules(const std::vector<Iso3>& globals, std::vector<Capsule>* out) const;
  // Capsules of one finger from its chain points (as returned by ChainPositions / FingerPoints),
  // appended to out.
  void FingerCapsules(int finger, const std::vector<Vec3>& points, std::vector<Capsule>* out) const;
  // Fingertip positions (thumb … pinky).
  std::array<Vec3, kNumFingers> Fingertips(const std::vector<Iso3>& globals) const;

 private:
  ResolvedHand hand_;
  std::array<FingerChainModel, kNumFingers> chains_;
  std::array<std::vector<double>, kNumFingers> radii_;
  std::array<int, kNumFingers> base_parent_ = {-1, -1, -1, -1, -1};
};

}  // namespace fingersynth
