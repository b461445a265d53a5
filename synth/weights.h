// The weights of the segment cost (step 3) and of the transition cost (step 4); the costs
// themselves are synth/motion_graph.h's. Part of the options (synth/options.h).
#pragma once

#include "absl/status/status.h"

namespace fingersynth::synth {

// Segment cost, per frame after time normalisation (Bitan et al.):
//   w_p‖P^I − P^D‖ + w_r‖R^I − R^D‖_F + w_c Σ_j‖R*_j − R_j‖,
// plus w_g × the contact sensors' difference at geometry_samples frames.
struct CostWeights {
  double position = 1.0;   // w_p, per metre of wrist position difference; ≥ 0
  double rotation = 0.15;  // w_r, per unit Frobenius norm of wrist rotation difference; ≥ 0
  double correction = 0.05;  // w_c, per unit of Σ_j ‖R*_j − R_j‖ of the candidate's variant; ≥ 0
  // w_g, per metre of RMS contact-sensor difference (SensorDifference in synth/motion_graph.h;
  // interaction segments of a database with contact sensors); ≥ 0, 0: off. The default was chosen
  // by nested selection over {0, 50, 150, 400} on the ManipNet leave-one-out, both modes
  // (docs/quality.md, "Geometry in retrieval").
  double geometry = 150.0;
  absl::Status Validate() const;
};

// Transition cost factors (see TransitionCost).
struct TransitionWeights {
  double pose = 0.1;       // per unit mean Frobenius norm of the joint rotation difference; ≥ 0
  double velocity = 0.01;  // per rad/s of mean joint angular-velocity difference; ≥ 0
  double consecutive_factor = 0.25;  // in [0, 1]
  absl::Status Validate() const;
};

}  // namespace fingersynth::synth
