// A take inferred from a bare BVH clip (issue 15, item 4: "BVH in, BVH out, no JSON needed"):
// `fingersynth synthesize --bvh CLIP.bvh [--unit-scale S] [--object MESH [--object-track T.bvh]
// --object-class C]…` builds the take JSON that a user would otherwise write by hand, writes it
// beside the result (so the run can be repeated and edited), and synthesizes it like any take,
// in process or over --server.
//
// What is inferred:
// - The motion: the clip itself, with the clip's file stem as its id (the output BVH is
//   <stem>.bvh).
// - The hands: core/hand_map.h FindHands (presets, then the structural rule), written as explicit
//   hand maps so that the take records what was found. A one-hand file whose names carry no side
//   (ManipNet's WRIST …) needs `hand_side`. A wrist without five finger chains (CMU-style bodies)
//   gets `graft_rigs`' hand of its side grafted (core/graft.h), and the grafted clip, written to
//   `grafted_bvh` in the clip's own unit with every original channel unchanged, is the take's
//   motion; without a rig it is an error. A skeleton with no hand at all (an object track, a
//   quadruped) is an error that says so.
// - The unit: unit_scale (metres per file unit) when given, else the candidate of
//   kInferUnitCandidates that makes the hand's length — the joint path from the wrist along the
//   middle finger to its last joint — nearest kInferHandLengthM on a log scale (both hands found:
//   their mean; with only wrists, the forearm's length against kInferForearmLengthM). The rule
//   and the length it saw are in the result's notes.
// - The colliders: one per object, the mesh in the clip's unit unless the object gives its own (the
//   track is always in the clip's unit), with the
//   pose of a root-only track BVH (the object's rigid motion, same frames as the clip) or, without
//   a track, static at the identity (the mesh already in the clip's world frame). Names are the
//   mesh stems, made unique.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "core/graft.h"
#include "core/hand_map.h"

namespace fingersynth {

// The typical length from the wrist joint along the middle finger to its last joint (metres).
inline constexpr double kInferHandLengthM = 0.17;
// The typical forearm (elbow joint to wrist joint), for clips with wrists and no fingers (metres).
inline constexpr double kInferForearmLengthM = 0.26;
// Units a BVH file is commonly in (metres per file unit): m, dm (ManipNet), cm, mm, inch.
inline constexpr double kInferUnitCandidates[] = {1.0, 0.1, 0.01, 0.001, 0.0254};

struct InferObject {
  std::string mesh;        // OBJ/OFF/STL/PLY path
  std::string track;       // root-only BVH of its rigid motion ("" = static at the identity)
  std::string class_name;  // collider class (required)
  std::optional<double> unit_scale;  // default: the clip's
};

struct InferTakeOptions {
  std::string bvh;                   // the clip
  std::optional<double> unit_scale;  // metres per file unit; inferred when absent
  std::optional<Side> hand_side;     // a one-hand file whose joint names carry no side
  std::vector<InferObject> objects;
  // [left, right] by the rig's shape (a mirrored rig's is its other side): for wrists without
  // fingers; the grafted hand is named by its wrist's side.
  std::array<std::optional<HandRig>, 2> graft_rigs;
  GraftOptions graft;
  // [left, right] by the wrist's side: the palm normal of a grafted hand in the clip's rest pose
  // (GraftOptions::palm_normal; overrides graft.palm_normal for that side).
  std::array<std::optional<Vec3>, 2> palm_normals;
  std::string grafted_bvh;  // where the grafted clip goes (needed when a hand is grafted)
};

struct InferredTake {
  std::string json;                // the take (schemas/take.schema.json), absolute paths
  std::string name;                // the clip's stem
  double unit_scale = 1;           // as given or inferred
  std::vector<std::string> notes;  // what was inferred and by which rule
};

absl::StatusOr<InferredTake> InferTake(const InferTakeOptions& options);

// The two halves of InferTake's hand step, shared with the FindHands RPC (service/) and
// `fingersynth hands`.
//
// The hands of a skeleton (FindHands with `hand_side` for a one-hand rig): the ones found, and the
// wrists without five finger chains, to graft when `graft_rigs` has the rig of their side. A side
// refused, a wrist without a rig (the error ends with `graft_hint`), or no hand and no wrist at all
// is an error naming `source`.
struct HandPlan {
  std::vector<HandSearch> found;   // kFound, left first
  std::vector<HandSearch> grafts;  // kWristOnly
  std::vector<std::string> notes;  // one per hand: its wrist and the rule that found it
};
absl::StatusOr<HandPlan> PlanHands(
    const Skeleton& skeleton, std::optional<Side> hand_side,
    const std::array<std::optional<HandRig>, 2>& graft_rigs, const std::string& source,
    const std::string& graft_hint = "grafting needs the database: --db");

// Grafts `plan.grafts` onto `motion` (in metres), each wrist the rig of its side (GraftHand with
// `graft`, the side's palm normal overriding graft.palm_normal). The maps are in plan order.
struct GraftedHands {
  Motion motion;
  std::vector<HandMap> maps;
  std::vector<std::string> notes;
};
absl::StatusOr<GraftedHands> GraftPlannedHands(
    Motion motion, const HandPlan& plan, const std::array<std::optional<HandRig>, 2>& graft_rigs,
    const GraftOptions& graft, const std::array<std::optional<Vec3>, 2>& palm_normals,
    const std::string& source);

}  // namespace fingersynth
