// Contact transfer (after step 7; goes past Bitan et al., whose output touches the object only
// where the chosen candidate's corrected variant happened to): where the evidence says a finger
// touches — the combined candidates' own captured contacts, or the output finger's nearness to
// the input's object — the output's fingertip is made to touch the input's object.
//
// 1. Votes (step 6, CombineCandidates): per output frame and finger, the fraction of the averaged
//    candidates (time-warped like their rotations) whose captured fingertip clearance to their own
//    take's colliders — the database's /hands/<side>/tip_clearance — was within
//    contact_distance_m.
// 2. By votes, a finger is in contact on the frames where its vote is at least contact_vote. Its
//    contact phase (by the evidence of 3) is ramped in and out over contact_ramp_s on either side
//    (smoothstep of the frame distance to the nearest contact frame): amount a ∈ [0, 1], 1 inside
//    the phase.
// 3. Evidence: "votes" (step 1), "proximity" (the output fingertip within contact_proximity_m
//    of the input's colliders: the candidate's finger, placed on the input's wrist, nearly
//    touches the input's object) or "either" (SynthesisOptions::contact_evidence).
// 4. After step 7, on every frame with a > 0, the finger is closed (or opened) along its curl
//    path until it touches the input's colliders (core/contact.h CloseToContact: its tip within
//    contact_target_m, or another phalanx at the surface first; the tip within contact_reach_m to
//    begin with; at most contact_max_curl_rad of flexion per joint; never deeper than step 7's
//    final_tolerance_m, by step 7's own capsule queries), and the output is
//    slerp(corrected, closed, a) per joint. Fingers that were free (a = 0) stay as they are, and
//    so do fingers whose surface is out of reach. Running after step 7 means the closing cannot
//    be undone by the correction's push-outs or fallbacks, and needs no correction itself.
#pragma once

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

// ContactTransferStats: synth/stage_types.h.

// Applies contact transfer to step 7's output in place: `votes` are step 6's
// (CombinedMotion::contact_votes; empty: none); motion->depth_after is raised where a closed
// finger's own depth (≤ final_tolerance_m) exceeds it.
absl::StatusOr<ContactTransferStats> TransferContact(const HandContext& ctx,
                                                     const std::vector<float>& votes,
                                                     CorrectedMotion* motion, Workspace* ws);

// The database frames of a hand whose contact sensors saw a surface (some sensor nearer than its
// cap), indexed by their sensors (exact search: results do not depend on a randomized build).
// A hand without sensors, or with sensors of another count than `sensors` says, gets none.
absl::StatusOr<ContactFrames> BuildContactFrames(const DbHand& hand,
                                                 const ContactSensorOptions& sensors);

// Step 2's amounts from the votes of one finger (frames values): exposed for tests.
std::vector<double> ContactAmounts(const std::vector<float>& votes, double vote, int ramp_frames);

}  // namespace fingersynth::synth
