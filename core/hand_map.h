// Hand maps: which joints of a skeleton are a hand's wrist and its five finger chains.
//
// A finger chain lists joints from the finger's base (MCP; the thumb's CMC) to its last joint, each
// the parent of the next. Joints between the wrist and a finger base (e.g. the metacarpal
// "LeftInHandIndex" of HumanIK/Perception-Neuron rigs) are part of the palm and are not moved by
// synthesis. The fingertip is, in order of preference: an explicit tip joint (Mixamo's
// "LeftHandIndex4"), the last joint's End Site when its offset is not zero, or an extrapolation
// along the last bone (HandModelOptions, hand_model.h).
//
// Presets are detected automatically:
// - "manipnet": WRIST, THUMB_CMC_FE, THUMB_CMC_AA, THUMB_MCP_FE, THUMB_IP_FE,
//   {INDEX,MIDDLE,RING,PINKY}_MCP, _PIP_FE, _DIP_FE. One hand per file, so the side must come from
//   the caller (the take file).
// - "humanik" family, with an optional namespace prefix ("mixamorig:", "mixamorig1:",
//   "Character1_"): {Left,Right}Hand, {Left,Right}Hand{Thumb,Index,Middle,Ring,Pinky}{1,2,3} and
//   the optional tip joint ...{4}. Reported as "mixamo" with a mixamorig prefix,
//   "perception_neuron" when LeftInHandIndex-style metacarpals exist, else "humanik".
// Any other skeleton is described by an explicit JSON hand map (schemas/hand_map.schema.json). A
// map that names missing joints, broken chains or two matching presets is refused with a message
// listing the problem.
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
const char* SideName(Side s);        // "left" / "right"
const char* FingerName(int finger);  // "thumb", "index", ...
absl::StatusOr<Side> ParseSide(std::string_view s);

struct HandMap {
  Side side = Side::kRight;
  std::string wrist;
  std::array<std::vector<std::string>, kNumFingers> fingers;  // joint names, base → last
  std::array<std::string, kNumFingers> tips;  // optional tip joint names ("" = none)
  std::string preset;  // "manipnet", "mixamo", "perception_neuron", "humanik" or "json"
};

// A hand map resolved against one skeleton: joint indices.
struct ResolvedHand {
  Side side = Side::kRight;
  int wrist = -1;
  std::array<std::vector<int>, kNumFingers> fingers;
  std::array<int, kNumFingers> tips = {-1, -1, -1, -1, -1};  // -1 = no tip joint
  // Every joint that belongs to a finger chain (what synthesis writes), sorted.
  std::vector<int> FingerJoints() const;
};

// Checks the map against the skeleton: every joint exists, each chain is parent-linked (2–5
// joints), the wrist is an ancestor of every finger base, tips are children of the last joint, no
// joint is used twice.
absl::StatusOr<ResolvedHand> ResolveHandMap(const HandMap& map, const Skeleton& skeleton);

// Finds the hands of a skeleton by preset. `single_hand_side` is the side of a one-hand file whose
// names carry no side (ManipNet). Returns one map per hand found (left first); an error if none or
// ambiguous.
absl::StatusOr<std::vector<HandMap>> DetectHandMaps(const Skeleton& skeleton,
                                                    std::optional<Side> single_hand_side = {});
// The detected map of one side.
absl::StatusOr<HandMap> DetectHandMap(const Skeleton& skeleton, Side side,
                                      bool side_in_names = true);

// Explicit JSON hand map (schemas/hand_map.schema.json):
//   {"side": "left", "wrist": "L_wrist",
//    "fingers": {"thumb": [...], "index": [...], "middle": [...], "ring": [...], "pinky": [...]},
//    "tips": {"index": "L_index_tip", ...}}
absl::StatusOr<HandMap> ParseHandMapJson(std::string_view json_text, const std::string& name);
std::string HandMapToJson(const HandMap& map);

}  // namespace fingersynth
