// The demo capture's actor: a Mixamo-named full-body skeleton with complete hands, and its
// kinematics.
//
// Rest pose (all rotation channels zero) is a T-pose facing +z with +y up: arms along ±x (left arm
// on +x), hands flat with fingers along the arm, palms facing −y and thumbs toward +z. Every finger
// has three joints (…Index1..3) and a tip joint (…Index4), as Mixamo exports do. Internally metres;
// files are written in centimetres (unit_scale 0.01), as Mixamo's are.
//
// ArmPose solves the arm analytically for a wrist target (two-bone IK with an elbow pole) and
// returns the local rotations of shoulder, upper arm, forearm and hand so that the hand reaches a
// world pose exactly when it is within reach (it is clamped to the reachable sphere otherwise).
#pragma once

#include <array>
#include <vector>

#include "core/hand_model.h"
#include "core/motion.h"

namespace fingersynth::democap {

struct ArmJoints {
  int shoulder = -1, arm = -1, forearm = -1, hand = -1;
};

struct DemoRig {
  Skeleton skeleton;
  int hips = -1, spine = -1, spine1 = -1, spine2 = -1, neck = -1, head = -1;
  std::array<ArmJoints, 2> arms;  // [0] left, [1] right
  std::array<HandModel, 2> hands;
  std::array<HandMap, 2> hand_maps;
};

// Builds the rig (deterministic; hand models with default options).
DemoRig MakeDemoRig();

// One frame's pose: local rotation per joint and the root position (metres).
struct Pose {
  std::vector<Quat> local;  // per joint, identity = rest
  Vec3 root = Vec3::Zero();
};
Pose RestPose(const DemoRig& rig);
// World transforms of all joints for a pose (FK on the rig's skeleton).
void PoseGlobals(const DemoRig& rig, const Pose& pose, std::vector<Iso3>* globals);

// Sets the arm of `side` (0 left, 1 right) so the hand's world transform becomes `wrist` (position
// and orientation of the hand joint), with the elbow bent toward `pole` (a world direction, e.g.
// down and back). The parent chain (spine) must already be posed. Returns the distance by which the
// target was out of reach (0 when reached).
double SolveArm(const DemoRig& rig, int side, const Iso3& wrist, const Vec3& pole, Pose* pose);

// World orientation of the hand joint of `side` whose fingers point along `fingers` and whose palm
// faces `palm` (both world directions; palm is made perpendicular to fingers).
Quat HandOrientation(int side, const Vec3& fingers, const Vec3& palm);
// A point on the palm's skin, in the hand joint's frame (where the hand touches what it holds).
Vec3 PalmSkinPoint(int side);

// Writes a pose into frame t of a motion on the rig's skeleton (Euler channels follow the previous
// frame's branch for continuity).
void WritePose(const DemoRig& rig, const Pose& pose, int t, Motion* motion);

}  // namespace fingersynth::democap
