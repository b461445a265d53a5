// Hand maps: which joints of a skeleton are a hand's wrist and its five finger chains.
//
// A finger chain lists joints from the finger's base (MCP; the thumb's CMC) to its last joint, each
// the parent of the next. Joints between the wrist and a finger base (e.g. the metacarpal
// "LeftInHandIndex" of HumanIK/Perception-Neuron rigs) are part of the palm and are not moved by
// synthesis. The fingertip is, in order of preference: an explicit tip joint (Mixamo's
// "LeftHandIndex4"), the last joint's End Site when its offset is not zero, or an extrapolation
// along the last bone (HandModelOptions, hand_model.h).
//
// Detection (FindHand, DetectHandMap) tries the presets first, then the structural rule; every
// result names the rule that found it (HandMap::preset) and, when a side is not found, why.
//
// Presets: naming conventions, each tolerating a namespace prefix in front of every name
// ("mixamorig:", "Character1_", "Armature|", "Bip001"); <S> is the side word, <s> its letter, <L>
// L or R. Optional joints in brackets; a chain lists base → last, a tip follows it.
// - "manipnet": WRIST, THUMB_CMC_FE, THUMB_CMC_AA, THUMB_MCP_FE, THUMB_IP_FE,
//   {INDEX,MIDDLE,RING,PINKY}_MCP, _PIP_FE, _DIP_FE. One hand per file, so the side must come from
//   the caller (the take file).
// - HumanIK family: <S>Hand, <S>Hand{Thumb,Index,Middle,Ring,Pinky}{1,2,3}, tip [..4]. Reported
//   as "mixamo" with a mixamorig prefix, "perception_neuron" when <S>InHandIndex-style metacarpals
//   exist, else "humanik". Rokoko Studio's default export uses these names.
// - "rokoko" (the Finger1..5 skeleton): <S>Hand, thumb <S>Finger1{Metacarpal,Proximal,Distal},
//   fingers N = 2..5 (index..pinky) [<S>FingerNMetacarpal] (palm), <S>FingerN{Proximal,Medial,
//   Distal}, tip [<S>FingerNTip].
// - "unity_humanoid": <S>Hand, "<S> {Thumb,Index,Middle,Ring,Little} {Proximal,Intermediate,
//   Distal}" (HumanTrait names) or the same without spaces (HumanBodyBones names). "vrm" (VRM 1.0):
//   leftHand, leftThumb{Metacarpal,Proximal,Distal}, left{Index,Middle,Ring,Little}{Proximal,
//   Intermediate,Distal}.
// - "ue4_mannequin" / "ue5_mannequin": hand_<s>, {thumb,index,middle,ring,pinky}_0{1,2,3}_<s>, tip
//   [.._04_leaf_<s>]; UE5's palm joints {index,middle,ring,pinky}_metacarpal_<s> make it "ue5" (the
//   thumb has none: thumb_01 is its base).
// - "biped" (3ds Max): "<P> <L> Hand", fingers N = 0..4 (thumb..pinky) "<P> <L> FingerN",
//   "..FingerN1", ["..FingerN2"], tip ["..FingerNNub"], <P> any prefix ("Bip01", "Bip001"); "_"
//   for the spaces also matches. Biped fingers may have two links.
// - "daz_genesis": <s>Hand, <s>{Thumb,Index,Mid,Ring,Pinky}{1,2,3}; Genesis 3/8 palm joints
//   <s>Carpal1..4.
// - "rigify" (Blender deform bones): DEF-hand.<L>, DEF-thumb.0{1,2,3}.<L>,
//   DEF-f_{index,middle,ring,pinky}.0{1,2,3}.<L>; palm joints DEF-palm.01..04.<L>; ORG-/MCH- copies
//   are ignored.
// - "seg" (numbered, as the SEG dataset's links): <S>Wrist or <S>Hand, fingers N = 0..4
//   <S>FingerN (or <S>FingerN0), <S>FingerN1, <S>FingerN2.
// A preset whose wrist and some finger joints exist, but not all, is reported with what it lacks.
//
// Structural rule, for rigs no preset names (rest pose = the offsets, every rotation zero;
// coordinates assumed right-handed):
// - Runs: below a joint the hierarchy splits into runs, maximal single-child paths to a leaf (leaf
//   side branches, e.g. nail helpers, are skipped); joints where runs branch are palm joints. A
//   wrist candidate is a joint at which runs of two or more joints ("chains") branch off, exactly
//   five of them below it (single-joint runs, like a prop joint, are ignored). More than two
//   candidates in one skeleton (a quadruped's paws) are all refused.
// - Thumb: the chain whose joints' centroid lies farthest from the line fitted through the other
//   four chains' centroids, at least 2 times (and 1.5 times the runner-up's score) their scatter
//   plus 5% of a chain's length.
// - Long fingers: a run of four or more joints starts with a metacarpal (palm) joint when the bone
//   to it is shorter than the bone after it. A finger then has at most three joints: a fourth leaf
//   is its tip, and so is the thumb's fourth when most fingers have tips. Leaves without rotation
//   channels, or named ..tip / ..end / ..nub / ..leaf, are tips.
// - Order: the four bases seen along the fingers, along their principal direction, from the
//   thumb's side: index, middle, ring, pinky.
// - A hand, not a crab or an elephant's head: the four fingers within 35° of their mean direction,
//   pointing away from the wrist and continuing the palm (within 60°), their bases a palm away from
//   the wrist (at least 0.35 times the fingers' length), lengths within a factor 2.5, the thumb 0.3
//   to 2.5 times their median length, all bases within 1.5 longest-finger lengths of each other.
// - Side: by the name tokens of the wrist, its chains and its arm (left / right / l / r, as in
//   "LeftHand", "hand_l", "DEF-hand.L", "lHand", "Bip01 L Hand"); else by position: up from the
//   root to the hands' common ancestor (the chest; +Y if that is the root), forward along the
//   cross-palm axes toward the thumbs (thumbs point forward in T and A poses), left = up × forward,
//   and the wrist's side of the chest. A lone hand without a body (a one-hand file) takes the
//   caller's side.
// - Wrist only: a wrist named by a preset, or by its tokens (hand / wrist and a side), with fewer
//   than five chains below it (CMU's LeftFingerBase→LeftHandIndex1 and LThumb).
// A skeleton neither rule reads is described by an explicit JSON hand map
// (schemas/hand_map.schema.json). A map that names missing joints or broken chains, or two matching
// presets, is refused with a message listing the problem.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "core/skeleton.h"
#include "core/status.h"

namespace fingersynth {

enum class Side { kLeft, kRight };
enum class Finger { kThumb = 0, kIndex, kMiddle, kRing, kPinky };
inline constexpr int kNumFingers = 5;
const char* SideName(Side s);  // "left" / "right"
inline Side OtherSide(Side s) { return s == Side::kLeft ? Side::kRight : Side::kLeft; }
const char* FingerName(int finger);  // "thumb", "index", ...
absl::StatusOr<Side> ParseSide(std::string_view s);

struct HandMap {
  Side side = Side::kRight;
  std::string wrist;
  std::array<std::vector<std::string>, kNumFingers> fingers;  // joint names, base → last
  std::array<std::string, kNumFingers> tips;  // optional tip joint names ("" = none)
  // The rule that made the map: a preset ("manipnet", "mixamo", "perception_neuron", "humanik",
  // "rokoko", "unity_humanoid", "vrm", "ue4_mannequin", "ue5_mannequin", "biped", "daz_genesis",
  // "rigify", "seg"), "structural", "json" or "rpc".
  std::string preset;
  // Detection only (not in the JSON form): how the rule found the hand, e.g. the structural rule's
  // thumb and side evidence, or which presets were incomplete before it.
  std::string detection;
  // The rig is the mirror image of a hand of its side (captured in a left-handed frame, as
  // ManipNet's is): its geometry is the other side's. Unset: decided when a take is loaded from
  // how the motion's fingers curl (core/take.h ResolveTakeHand), else false. JSON "mirrored".
  std::optional<bool> mirrored;
};

// A hand map resolved against one skeleton: joint indices.
struct ResolvedHand {
  Side side = Side::kRight;
  int wrist = -1;
  std::array<std::vector<int>, kNumFingers> fingers;
  std::array<int, kNumFingers> tips = {-1, -1, -1, -1, -1};  // -1 = no tip joint
  bool mirrored = false;                                     // HandMap::mirrored, decided
  // Every joint that belongs to a finger chain (what synthesis writes), sorted.
  std::vector<int> FingerJoints() const;
  // The side whose geometry the hand has: its side, the other one when mirrored. The side-dependent
  // conventions of the hand's geometry (palm normal, abduction, the graft's frame) use it.
  Side geometric_side() const { return mirrored ? OtherSide(side) : side; }
};

// Checks the map against the skeleton: every joint exists, each chain is parent-linked (2–5
// joints), the wrist is an ancestor of every finger base, tips are children of the last joint, no
// joint is used twice.
absl::StatusOr<ResolvedHand> ResolveHandMap(const HandMap& map, const Skeleton& skeleton);

// How the search for one side's hand ended.
enum class HandSearchOutcome {
  kFound,      // `map` is the hand
  kWristOnly,  // a wrist (`wrist`, by name) with fewer than five finger chains below it, e.g. CMU's
               // LeftFingerBase→LeftHandIndex1 and LThumb: fingers must be added before synthesis
  kNotFound,   // no hand and no named wrist for this side
  kRefused,    // conflicting evidence: several presets or candidates, names that contradict the
               // geometry, a preset whose hierarchy is broken
};
const char* HandSearchOutcomeName(HandSearchOutcome o);  // "found", "wrist_only", ...

struct HandSearch {
  Side side = Side::kRight;
  HandSearchOutcome outcome = HandSearchOutcome::kNotFound;
  HandMap map;         // kFound
  std::string wrist;   // the wrist concerned ("" if none)
  std::string rule;    // what found the hand or the wrist: a preset or "structural" ("" if none)
  std::string reason;  // how the hand was found, or why not (incomplete presets, structural search)
  int finger_chains = 0;  // chains of two or more joints below `wrist` (kWristOnly: 0–4)
  // OK when found; NotFound for kNotFound and kWristOnly; InvalidArgument for kRefused.
  absl::Status ToStatus() const;
};

// Finds one side's hand: presets first, then the structural rule. `side_in_names` false means a
// one-hand file whose names carry no side (ManipNet): the caller's side is the hand's.
HandSearch FindHand(const Skeleton& skeleton, Side side, bool side_in_names = true);
// Both sides ([0] left, [1] right). With `single_hand_side`, a one-hand file: only that side is
// searched, as FindHand(skeleton, side, false).
std::array<HandSearch, 2> FindHands(const Skeleton& skeleton,
                                    std::optional<Side> single_hand_side = {});

// Finds the hands of a skeleton (FindHands). `single_hand_side` is the side of a one-hand file
// whose names carry no side (ManipNet). Returns one map per hand found (left first); an error if
// none (NotFound, with each side's reason) or if a side is refused.
absl::StatusOr<std::vector<HandMap>> DetectHandMaps(const Skeleton& skeleton,
                                                    std::optional<Side> single_hand_side = {});
// The detected map of one side (FindHand(...).ToStatus() on failure).
absl::StatusOr<HandMap> DetectHandMap(const Skeleton& skeleton, Side side,
                                      bool side_in_names = true);

// The structural rule alone, ignoring presets: every hand-like joint of the skeleton.
struct StructuralHand {
  HandMap map;               // preset "structural"; map.side is `side` when known
  std::optional<Side> side;  // from names or the body; unknown for a hand without either
  std::string evidence;      // thumb, order and side evidence
};
struct StructuralSearch {
  std::vector<StructuralHand> hands;
  std::string summary;  // what the search saw: candidates refused and why
};
StructuralSearch FindHandsByStructure(const Skeleton& skeleton);

// Explicit JSON hand map (schemas/hand_map.schema.json):
//   {"side": "left", "wrist": "L_wrist",
//    "fingers": {"thumb": [...], "index": [...], "middle": [...], "ring": [...], "pinky": [...]},
//    "tips": {"index": "L_index_tip", ...}}
absl::StatusOr<HandMap> ParseHandMapJson(std::string_view json_text, const std::string& name);
std::string HandMapToJson(const HandMap& map);

}  // namespace fingersynth
