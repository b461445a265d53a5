// Where a candidate's finger rotations come from — a class's corrected variant R* or the captured
// R of a database segment — and its time warp onto an input segment of another length. Shared by
// steps 3 (geometry probes), 4 (join states) and 6 (combination).
#pragma once

#include <cstddef>

#include "core/check.h"
#include "core/math.h"
#include "index/database.h"
#include "synth/motion_graph.h"

namespace fingersynth::synth {

inline Quat ReadQuat(const float* p) { return Quat(p[0], p[1], p[2], p[3]).normalized(); }

struct Source {
  const DbHand* hand = nullptr;
  const DbSegment* segment = nullptr;
  int variant_class = -1;  // -1: captured rotations
  // The J × 4 floats of the segment's i-th frame (0 ≤ i < length()).
  const float* Row(int i) const {
    const int j4 = hand->num_joints() * 4;
    if (variant_class >= 0) {
      FS_DCHECK(variant_class < static_cast<int>(hand->variants.size()));
      const size_t at = static_cast<size_t>(segment->variant_row + i) * j4;
      FS_DCHECK(i >= 0 && i < length() &&
                at + j4 <= hand->variants[variant_class].rotations.size());
      return &hand->variants[variant_class].rotations[at];
    }
    const size_t at = static_cast<size_t>(segment->row_begin + i) * j4;
    FS_DCHECK(i >= 0 && i < length() && at + j4 <= hand->rotations.size());
    return &hand->rotations[at];
  }
  int length() const { return segment->length(); }
};

// Frame i of a source time-warped onto n frames (frame i ↔ source position i (m−1)/(n−1)): J
// rotations into out.
void WarpFrame(const Source& src, int n, int i, int num_joints, Quat* out);
// All n frames (n × J rotations).
void WarpInto(const Source& src, int n, int num_joints, Quat* out);
// Finger state at the first (start = true) or last frame of a source warped onto n frames of
// spacing dt.
JoinState EndState(const Source& src, int n, double dt, bool start);

}  // namespace fingersynth::synth
