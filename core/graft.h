// Grafting a database's hand rig onto a wrist that has no fingers (issue 15, item 1): CMU-style and
// keyframed bodies whose wrists end in nothing, or in degenerate stubs (CMU's LeftFingerBase →
// LeftHandIndex1 and LThumb), get the five finger chains synthesis needs.
//
// What is added below the take's wrist W:
// - a hand-frame joint "<Side>HandFrame" with three rotation channels held at one constant rotation
//   R for every frame, and
// - the rig's finger chains under it: its joints' rest offsets scaled by s, one joint per rig joint
//   with three rotation channels (zero: the rig's rest pose), the last joint of each chain with an
//   End Site kGraftTipRatio times its own bone along the same direction.
// Under the hand frame the chains are the rig itself (scaled), so the rig's captured local finger
// rotations mean the same motion on the grafted hand and synthesis serves it as it serves the
// database's own rig (the rig check's overall scale, synth/options.h rig_scale_limit). The hand
// map's wrist is the hand frame, so the wrist trajectories that retrieval compares are in the
// database's wrist convention.
//
// Conventions:
// - The canonical hand frame of the rig, in its wrist's frame: the long axis a from the wrist to
//   the middle finger's knuckle, the palm normal n ⟂ a (right hand: c × a, left: a × c, where c
//   runs from the pinky's knuckle to the index's, toward the thumb side: a right hand along −x
//   with its thumb toward +z faces −y). A chain's knuckle is its third joint from the end (its
//   first for chains of three joints or fewer), so metacarpal joints do not count.
// - The take's: its forearm direction A, the wrist's own offset from its parent (the rest pose is
//   BVH's zero rotations, where every joint's frame is the world's), and the palm normal N:
//   GraftOptions::palm_normal when given (`synthesize --bvh … --left-palm-normal X Y Z`, per
//   side), else the body's down direction (the T-pose's palms face down; the up axis is the
//   world axis nearest the direction from the root to the highest joint in the rest pose), made
//   ⟂ A. R maps (a, n) onto (A, N).
// - Scale: s = target ÷ the rig's hand length (the joint path from the wrist along the middle
//   finger to its last joint), target = GraftOptions::hand_length_m when given, else
//   kGraftHandToForearm × the forearm's length (|A| before normalizing).
// - Names: "<Side>Hand<Finger><k>" (Mixamo's convention without a namespace: LeftHandThumb1 …
//   RightHandPinky3), k from 1 along the chain; a name the skeleton already has gets the prefix
//   "fs_" (CMU already has LeftHandIndex1).
// Every original joint, offset and channel value stays as it was; the written BVH lists the new
// joints (and their channels) under the wrist.
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/hand_map.h"
#include "core/motion.h"

namespace fingersynth {

// The rig's wrist-to-middle-last-joint length over the forearm's: 0.64 (about 16.6 cm over 26 cm
// for an adult; the demo capture's Mixamo body measures 0.67).
inline constexpr double kGraftHandToForearm = 0.64;
// A forearm this close to vertical (degrees) takes the hanging arm's palm convention.
inline constexpr double kGraftVerticalDeg = 30;
// The End Site of a grafted chain's last joint, as a fraction of that joint's own bone.
inline constexpr double kGraftTipRatio = 0.8;

// A hand rig to graft: the database's (index/database.h DbHand) or any other.
struct HandRig {
  Side side = Side::kRight;
  bool mirrored = false;  // the mirror image of a `side` hand (core/hand_map.h HandMap::mirrored)
  std::array<int, kNumFingers> chain_lengths = {};  // joints per finger, thumb … pinky
  std::vector<Vec3> rest_offsets;  // Σ chain_lengths, base → last per finger (m)
};

// The rig of a skeleton's hand: each chain's first joint offset from the wrist itself (in-hand
// joints between, as Perception Neuron has, are folded in), the others from their parents.
HandRig RigOf(const Skeleton& skeleton, const ResolvedHand& hand);

// How a hand's fingers curl, the evidence for HandMap::mirrored: over up to kCurlFrames frames
// spread over the clip, the mean offset of the index, middle and ring fingers' last joints from
// their knuckles along the palm normal the side's convention gives (the rig frame above, as if
// not mirrored), in the wrist's frame, over the hand's length. Fingers curl toward the palm, so a
// value below −kMirrorCurl says the rig is mirrored and one above kMirrorCurl that it is not; flat
// or frozen fingers in between say nothing. `rotation(frame, k)` is the local rotation of the rig's
// joint k (flat, thumb … pinky) at that frame.
inline constexpr int kCurlFrames = 64;
inline constexpr double kMirrorCurl = 0.02;
double CurlAlongPalm(const HandRig& rig, int frames,
                     const std::function<Quat(int frame, int joint)>& rotation);
// The decision for a hand of a motion: true or false by the curl, nullopt without evidence.
std::optional<bool> MirroredByCurl(const Motion& motion, const ResolvedHand& hand);
// The rig of a stored hand (the database's /hands/<side> records, index/database.h): its rest
// offsets (J × 3 metres, thumb … pinky, base → last) and, for `mirrored` by the curl, its captured
// local rotations (frames × J × 4, w x y z; fewer: not mirrored).
HandRig RigOfRecords(Side side, const std::array<int, kNumFingers>& chain_lengths,
                     const std::vector<float>& rest_offsets, const std::vector<float>& rotations,
                     int frames);

// The hand lengths a graft accepts (metres): an adult's is ~0.19, and the range leaves room for
// dolls and giants while refusing what no rig means (1e300 m made every offset infinite).
inline constexpr double kMinGraftHandLengthM = 1e-3;
inline constexpr double kMaxGraftHandLengthM = 100;

struct GraftOptions {
  // The target hand length (see above), in [kMinGraftHandLengthM, kMaxGraftHandLengthM].
  std::optional<double> hand_length_m;
  std::optional<Vec3> palm_normal;  // the take's palm normal in the wrist's rest frame
  std::optional<Vec3> long_axis;    // the take's hand direction there; default the forearm's
  // The grafted hand's side (the wrist's); default the rig's. Its map is mirrored when the rig's
  // shape (geometric side) is not this side.
  std::optional<Side> side;
};

// A hand's own canonical frame and size in its wrist's rest frame, by the rig convention above:
// the long axis to the middle knuckle, the palm normal from the knuckles and the side, the length
// along the joint path from the wrist to the middle finger's last joint. Retargeting grafts the
// database's rig onto a take's hand by these (synth/synthesize.h).
struct HandGeometry {
  Vec3 long_axis = Vec3::UnitX();
  Vec3 palm_normal = Vec3::UnitY();
  double length_m = 0;
};
absl::StatusOr<HandGeometry> MeasureHand(const Skeleton& skeleton, const ResolvedHand& hand);

struct GraftResult {
  Motion motion;  // the take's clip with the grafted joints
  HandMap map;    // the grafted hand (preset "graft")
  double scale = 1;
  std::string note;  // the frame, scale and names used
};

// Grafts `rig` onto the joint `wrist` of `motion` (a wrist with fewer than five finger chains).
absl::StatusOr<GraftResult> GraftHand(const Motion& motion, const std::string& wrist,
                                      const HandRig& rig, const GraftOptions& options = {});

// Files `rig` under its geometric side (0 left, 1 right) for grafting (core/take_infer.h
// InferTakeOptions::graft_rigs): a mirrored left hand is shaped as a right hand.
inline void PutGraftRig(const HandRig& rig, std::array<std::optional<HandRig>, 2>* rigs) {
  const Side shape = rig.mirrored ? OtherSide(rig.side) : rig.side;
  (*rigs)[shape == Side::kLeft ? 0 : 1] = rig;
}

}  // namespace fingersynth
