// Fingertip contact: how far each fingertip is from the colliders, and closing (or opening) a
// finger until its tip touches a surface.
//
// Clearance of a fingertip: the signed distance of the tip point to the nearest collider surface
// minus the radius of the finger's last capsule (metres; ≤ 0 when the tip sphere touches or enters
// the surface). The evaluation's contact metric (synth/metrics.h), the database's per-frame tip
// clearances (ingest) and contact transfer (synth/contact_stage.h) all use this one definition.
//
// Closing to contact moves the finger along its curl path: every limited joint's flexion angle
// (core/ik.h's limit decomposition; abduction and twist kept) changes by the same amount u,
// clamped to its limits — u > 0 curls the finger toward the palm, u < 0 opens it. The search
// looks for the |u| ≤ max_curl_rad nearest zero at which the finger first touches a surface:
// its tip's clearance falls to target_m, or one of its capsules would penetrate deeper than
// max_depth_m (another phalanx met the surface first: the finger then rests against it, at the
// last pose before that depth). It steps out in both directions (scan_steps each, the closing
// direction first at equal |u|) until a step touches, then bisects that step (bisect_steps).
// Fingers whose tip is farther than reach_m from every surface, whose curl path never touches
// one, or that already penetrate deeper than max_depth_m, are left alone: contact is only made
// where the surface is within the finger's reach, and the result never penetrates deeper than
// max_depth_m (by the same capsule queries as the collision correction).
#pragma once

#include <array>
#include <span>
#include <vector>

#include "core/collider_geometry.h"
#include "core/hand_model.h"
#include "core/math.h"
#include "core/skeleton.h"
#include "core/status.h"

namespace fingersynth {

struct PlacedCollider;

// Clearance of a sphere (centre `tip`, radius `radius`, world) to the nearest collider, capped at
// `cap` (colliders whose bounds are farther than the cap are not queried). `cap` ≥ 0. With
// `approximate`, meshes with a distance grid answer from the grid where it covers the point
// (within its error bound; for screening), else exactly.
double TipClearance(const Vec3& tip, double radius, std::span<const PlacedCollider> colliders,
                    double cap, bool approximate = false);
// The five fingertips' clearances (thumb … pinky) of a hand posed by `globals`.
std::array<double, kNumFingers> TipClearances(const HandModel& model,
                                              const std::vector<Iso3>& globals,
                                              std::span<const PlacedCollider> colliders,
                                              double cap);

struct ContactCloseOptions {
  // A tip farther than this from every surface is left alone (metres). (0, 1).
  double reach_m = 0.02;
  // The tip is moved until its clearance is at most this (metres); in [0, reach_m). The final
  // correction then keeps it out of the surface.
  double target_m = 0.001;
  // Largest change of each joint's flexion along the curl path (radians). (0, π].
  double max_curl_rad = 45 * kDegToRad;
  // Steps of the coarse scan in each direction (each one forward-kinematics evaluation and one
  // distance query per collider); ≥ 1. Bisection steps within the step that reaches the surface;
  // ≥ 0.
  int scan_steps = 8;
  int bisect_steps = 8;
  // No capsule of the result penetrates deeper than this (metres; ≥ 0), counted as the collision
  // correction counts it: the first bone without its palm_fraction nearest the palm, capsule
  // queries with `capsule`.
  double max_depth_m = 0.0005;
  double palm_fraction = 0.0;  // in [0, 1)
  // The capsule queries; with capsule.approximate the tip clearances also come from the grids.
  CapsuleQueryOptions capsule;
  absl::Status Validate() const;
};

struct ContactCloseResult {
  bool in_reach = false;  // the tip was within reach_m of a surface
  bool touching = false;  // the result's tip clearance ≤ target_m (already, or after the move)
  bool resting = false;   // the move stopped where another capsule met a surface
  double curl_rad = 0;    // the u applied (0 when nothing moved)
  double clearance_before = 0, clearance_after = 0;  // metres, capped at reach_m
  double depth_after = 0;  // the result's deepest capsule penetration (metres; 0 when not measured:
                           // out of reach, or touching already)
};

// Contact sensors: signed distances to the colliders at fixed points of the hand's frame, a
// description of the surface around the hand that does not depend on the object (ManipNet's
// proximity sensors are the anchor). The points are, for each finger (thumb … pinky), its
// fingertip at curl_samples evenly spaced curls u ∈ [0, curl_max] from the rest pose (every
// limited joint's flexion = u, clamped to its limits; rest = all rotations zero, the flat hand):
// where that finger's tip goes when it closes. They are fixed in the wrist's frame (the rig's own
// bone lengths), so the same rule gives comparable points on every rig of the same layout. A
// sensor's value is the signed distance of its point to the nearest collider surface, clamped to
// [−cap_m, cap_m] (metres); meshes with a distance grid answer from the grid where it covers the
// point (within its error bound), else exactly.
struct ContactSensorOptions {
  int curl_samples = 5;                   // per finger; in [1, 32]
  double curl_max_rad = 100 * kDegToRad;  // in [0, π]
  double cap_m = 0.03;                    // in (0, 1)
  int count() const { return kNumFingers * curl_samples; }
  absl::Status Validate() const;
};

// The sensor points in the wrist's frame (count() of them, finger-major).
std::vector<Vec3> ContactSensorPoints(const HandModel& model, const Skeleton& skeleton,
                                      const ContactSensorOptions& options);
// The sensors' values for the wrist at `wrist` (world): count() floats into out.
void MeasureContactSensors(std::span<const Vec3> points, const Iso3& wrist,
                           std::span<const PlacedCollider> colliders,
                           const ContactSensorOptions& options, float* out);

// The finger's rotations curled by u along its curl path (see above) into *out.
void CurlFinger(const HandModel& model, int finger, const std::vector<Quat>& rotations, double u,
                std::vector<Quat>* out);
// The finger's deepest capsule penetration (metres), counted as CloseToContact counts it
// (options.palm_fraction, options.capsule).
double FingerPenetration(const HandModel& model, int finger, const Iso3& base,
                         const std::vector<Quat>& rotations,
                         std::span<const PlacedCollider> colliders,
                         const ContactCloseOptions& options);

// The finger `finger` of `model`, chain base `base` (world), local rotations `rotations` (base →
// last): writes the closed (or opened) rotations into *out (a copy of `rotations` when nothing
// moves) and returns what happened.
ContactCloseResult CloseToContact(const HandModel& model, int finger, const Iso3& base,
                                  const std::vector<Quat>& rotations,
                                  std::span<const PlacedCollider> colliders,
                                  const ContactCloseOptions& options, std::vector<Quat>* out);

}  // namespace fingersynth
