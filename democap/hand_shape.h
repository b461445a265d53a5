// Finger poses of the demo actor as a few intuitive parameters, and closing fingers onto geometry.
//
// A HandShape gives each finger a proximal curl (MCP; the thumb's CMC), a distal curl (PIP and DIP;
// the thumb's MCP and IP), both in [−0.2, 1] (0 flat, 1 fully bent, negative = hyperextended), and
// a spread (abduction, −1..1; positive toward the little finger). The thumb also has an opposition
// in [0, 1] (CMC abduction across the palm). Joint angles at curl 1: MCP 85°, PIP 100°, DIP 70°;
// thumb CMC 40°, MCP 50°, IP 70°.
//
// CloseOnto closes each finger of a hand toward a target shape and stops it at first contact with
// the given colliders (bisection on the curl, then the same for the distal joints alone, so fingers
// wrap around an object as real ones do): the result penetrates nothing by more than `tolerance_m`.
#pragma once

#include <array>
#include <span>

#include "core/correction.h"
#include "democap/rig.h"

namespace fingersynth::democap {

struct HandShape {
  std::array<double, 5> proximal = {0.15, 0.15, 0.15, 0.15, 0.15};
  std::array<double, 5> distal = {0.2, 0.2, 0.2, 0.2, 0.2};
  std::array<double, 5> spread = {0, 0, 0, 0, 0};
  double opposition = 0.3;

  static HandShape Lerp(const HandShape& a, const HandShape& b, double t);
};

// Local rotations of one finger's joints for a shape.
std::vector<Quat> FingerRotations(const HandModel& model, int finger, const HandShape& shape);
// Writes the shape into a pose (all five fingers of the hand of `side`).
void ApplyHandShape(const DemoRig& rig, int side, const HandShape& shape, Pose* pose);

// Deepest penetration (metres) of one finger in `shape` with the hand's wrist at `wrist_world`.
double FingerDepth(const HandModel& model, int finger, const Iso3& hand_world,
                   const HandShape& shape, std::span<const PlacedCollider> colliders);

// The deepest finger-capsule penetration of a hand in `shape` (all fingers), with its world normal.
WorldPenetration HandPenetration(const HandModel& model, const Iso3& hand_world,
                                 const HandShape& shape, std::span<const PlacedCollider> colliders);
// The same for a posed skeleton (global joint transforms), as an independent check of written
// poses.
WorldPenetration HandPenetrationOfPose(const HandModel& model, const std::vector<Iso3>& globals,
                                       std::span<const PlacedCollider> colliders);

// Closes `from` toward `to` finger by finger, stopping each at contact (see header comment).
// Fingers that touch nothing reach `to`. `touching[f]` tells which stopped on contact.
HandShape CloseOnto(const HandModel& model, const Iso3& hand_world, const HandShape& from,
                    const HandShape& to, std::span<const PlacedCollider> colliders,
                    double tolerance_m, std::array<bool, 5>* touching = nullptr);

// Opens each penetrating finger of `shape` (toward `open`) just enough to clear the colliders.
HandShape OpenUntilClear(const HandModel& model, const Iso3& hand_world, const HandShape& shape,
                         const HandShape& open, std::span<const PlacedCollider> colliders,
                         double tolerance_m);

}  // namespace fingersynth::democap
