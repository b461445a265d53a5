// Evaluation metrics (the protocol of ../shared/DESIGN.md): synthesized finger motion of one hand
// against the captured fingers of the same take.
//
// Per frame:
// - joint angle error: mean over the finger joints of the geodesic angle between the synthesized
//   and captured local rotations (degrees);
// - fingertip error: mean over the five fingertips of their distance in the wrist's frame (mm);
// - penetration: the deepest finger-capsule penetration into the take's colliders (metres), counted
//   as the collision correction counts it (the palm part of each finger's first bone excluded),
//   for the output and, for reference, for the capture itself;
// - contact: a fingertip is in contact when the sphere of its last bone's radius around it is
//   within contact_distance_m of a collider surface; precision / recall of the output's contacts
//   against the capture's, over all (frame, finger) pairs; per finger; and the misses (the
//   capture touches, the output does not) by how far the output's tip is from the surface
//   (contact_miss_bins_m: within the first bound, the second, beyond), which tells a finger that
//   nearly touches from one held open.
// Over the take: angular jerk, the mean norm of the third finite difference of each joint's
// rotation (rad/s³), for the output and the capture; angular speed, the mean angle between
// consecutive frames' local rotations over the frame time (the speed ratio output ÷ capture tells
// a hand that moves like the capture, 1, from one held still, 0).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/correction.h"
#include "core/hand_model.h"
#include "core/take.h"

namespace fingersynth::synth {

struct MetricOptions {
  double contact_distance_m = 0.005;    // fingertip contact threshold (metres); ≥ 0
  double penetration_report_m = 0.001;  // frames deeper than this are counted (metres); ≥ 0
  // Bounds of the contact misses' bins (metres): (contact_distance_m, [0]], ([0], [1]], beyond.
  // contact_distance_m < [0] < [1] < 1.
  std::array<double, 2> contact_miss_bins_m = {0.01, 0.02};
  CorrectionOptions counting;  // palm_fraction_of_first_bone and the capsule queries
  absl::Status Validate() const;
};

struct HandMetrics {
  int frames = 0;
  std::vector<double> angle_error_deg;  // per frame
  std::vector<double> fingertip_error_mm;
  // Per frame, the mean angle between each finger bone's direction (joint → next joint, the last
  // → the fingertip) in the output and in the capture, in the wrist's frame: a joint-angle error
  // that ignores twist about the bones, which rigs define differently (cross-rig comparison).
  std::vector<double> bone_direction_error_deg;
  // The hand's length (core/graft.h MeasureHand): fingertip errors over it compare rigs.
  double hand_length_m = 0;
  std::vector<double> penetration_m;          // output, per frame
  std::vector<double> capture_penetration_m;  // the capture's own, per frame
  long contact_tp = 0, contact_fp = 0, contact_fn = 0;
  std::array<long, kNumFingers> finger_tp{}, finger_fp{}, finger_fn{};  // thumb … pinky
  std::array<long, 3> miss_bins{};    // the misses by the output tip's clearance (MetricOptions)
  double jerk = 0, capture_jerk = 0;  // mean angular jerk (rad/s³)
  // Sums for pooling hands and takes (jerk pooled by its sample count).
  long jerk_samples = 0;
  // Mean angular speed of the finger joints (rad/s; consecutive frames' local rotations), pooled
  // by its sample count like jerk.
  double speed = 0, capture_speed = 0;
  long speed_samples = 0;
};

// `output` is the synthesized motion of the hand's motion file (same skeleton and frames as the
// capture's); `model` the hand's HandModel.
absl::StatusOr<HandMetrics> CompareHand(const Take& capture, int hand, const HandModel& model,
                                        const Motion& output, const MetricOptions& options = {});

// Pooled summary of several hands (and takes).
struct MetricSummary {
  int frames = 0;
  double angle_error_deg = 0;     // mean over frames
  double fingertip_error_mm = 0;  // mean over frames
  // The same over each hand's length, %: independent of the rig's size and joints (cross-rig).
  double fingertip_error_pct = 0;
  double bone_direction_error_deg = 0;  // mean over frames
  double penetration_mean_mm = 0, penetration_p95_mm = 0, penetration_max_mm = 0;
  double frames_over_pct = 0;  // % of frames deeper than penetration_report_m
  double capture_penetration_mean_mm = 0, capture_penetration_p95_mm = 0,
         capture_penetration_max_mm = 0;
  double contact_precision = 0, contact_recall = 0;
  std::array<double, kNumFingers> finger_precision{}, finger_recall{};  // thumb … pinky
  std::array<double, 3> miss_fraction{};  // the misses by bin (MetricOptions), fractions of all
  double jerk = 0, capture_jerk = 0, jerk_ratio = 0;
  // Mean finger joint speed (°/s) of the output and of the capture, and their ratio: a hand held
  // still scores 0, one as lively as the capture 1.
  double speed_deg_s = 0, capture_speed_deg_s = 0, speed_ratio = 0;
};
MetricSummary Summarize(const std::vector<const HandMetrics*>& hands,
                        const MetricOptions& options = {});

}  // namespace fingersynth::synth
