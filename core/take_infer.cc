#include "core/take_infer.h"

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/str_cat.h"
#include "core/bvh.h"

namespace fingersynth {
namespace {

std::string Absolute(const std::string& path) {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::absolute(path, ec);
  return ec ? path : p.lexically_normal().string();
}

// The joint path length (file units) from the wrist along the middle finger to its last joint.
double HandLength(const Skeleton& sk, const HandMap& map) {
  double length = 0;
  for (const std::string& name : map.fingers[2]) {
    const int j = sk.Find(name);
    if (j >= 0) length += sk.joint(j).offset.norm();
  }
  return length;
}

}  // namespace

absl::StatusOr<InferredTake> InferTake(const InferTakeOptions& options) {
  if (options.unit_scale && !(*options.unit_scale > 0 && std::isfinite(*options.unit_scale))) {
    return absl::InvalidArgumentError("--unit-scale must be a finite number > 0");
  }
  FS_ASSIGN_OR_RETURN(const Motion clip, ReadBvh(options.bvh));  // in file units
  const Skeleton& sk = clip.skeleton();
  InferredTake out;
  out.name = std::filesystem::path(options.bvh).stem().string();
  if (out.name.empty()) out.name = "clip";

  // Hands: found, or wrists to graft.
  FS_ASSIGN_OR_RETURN(const HandPlan plan,
                      PlanHands(sk, options.hand_side, options.graft_rigs, options.bvh));
  out.notes = plan.notes;
  std::vector<HandMap> hands;
  for (const HandSearch& s : plan.found) hands.push_back(s.map);
  const std::vector<HandSearch>& grafts = plan.grafts;

  // Unit.
  if (options.unit_scale) {
    out.unit_scale = *options.unit_scale;
    out.notes.push_back(absl::StrCat("unit: ", out.unit_scale, " m per file unit (given)"));
  } else {
    // The hands found, else the forearms of the wrists to graft.
    double length = 0;
    double reference = kInferHandLengthM;
    const char* what = "the hand is";
    const char* along = "from the wrist to the middle finger's last joint";
    if (!hands.empty()) {
      for (const HandMap& h : hands) length += HandLength(sk, h) / hands.size();
    } else {
      reference = kInferForearmLengthM;
      what = "the forearm is";
      along = "from the elbow to the wrist";
      for (const HandSearch& g : grafts) {
        const int w = sk.Find(g.wrist);
        if (w >= 0) length += sk.joint(w).offset.norm() / grafts.size();
      }
    }
    if (!(length > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(options.bvh, ": ", what,
                       " of zero length, so the unit cannot be inferred: give "
                       "--unit-scale"));
    }
    double best = kInferUnitCandidates[0], best_err = INFINITY;
    for (double c : kInferUnitCandidates) {
      const double err = std::abs(std::log(length * c / reference));
      if (err < best_err) best = c, best_err = err;
    }
    out.unit_scale = best;
    out.notes.push_back(absl::StrCat("unit: ", best, " m per file unit (inferred: ", what, " ",
                                     length, " file units ", along, ", ", length * best,
                                     " m at this unit; --unit-scale overrides)"));
  }

  // Grafts: the clip in metres, each wrist given the rig of its side, written in the clip's unit.
  std::string motion_file = Absolute(options.bvh);
  if (!grafts.empty()) {
    if (options.grafted_bvh.empty()) {
      return absl::InvalidArgumentError("InferTake: grafting needs grafted_bvh");
    }
    BvhReadOptions read;
    read.unit_scale = out.unit_scale;
    FS_ASSIGN_OR_RETURN(Motion clip_m, ReadBvh(options.bvh, read));
    FS_ASSIGN_OR_RETURN(GraftedHands g,
                        GraftPlannedHands(std::move(clip_m), plan, options.graft_rigs,
                                          options.graft, options.palm_normals, options.bvh));
    const Motion& grafted = g.motion;
    hands.insert(hands.end(), g.maps.begin(), g.maps.end());
    out.notes.insert(out.notes.end(), g.notes.begin(), g.notes.end());
    FS_RETURN_IF_ERROR(WriteBvh(grafted, options.grafted_bvh));
    motion_file = Absolute(options.grafted_bvh);
    out.notes.push_back(absl::StrCat("wrote the grafted clip to ", options.grafted_bvh));
  }

  nlohmann::json take;
  take["name"] = out.name;
  take["description"] =
      absl::StrCat("inferred by fingersynth synthesize --bvh from ", Absolute(options.bvh));
  take["unit_scale"] = out.unit_scale;
  take["motions"] = nlohmann::json::array({{{"id", out.name}, {"file", motion_file}}});
  take["hands"] = nlohmann::json::array();
  for (const HandMap& h : hands) {
    take["hands"].push_back({{"side", SideName(h.side)},
                             {"motion", out.name},
                             {"hand_map", nlohmann::json::parse(HandMapToJson(h))}});
  }
  take["colliders"] = nlohmann::json::array();
  std::set<std::string> names;
  for (size_t i = 0; i < options.objects.size(); ++i) {
    const InferObject& o = options.objects[i];
    if (o.class_name.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--object ", o.mesh, " (object ", i + 1, "): needs --object-class"));
    }
    if (o.unit_scale && !(*o.unit_scale > 0 && std::isfinite(*o.unit_scale))) {
      return absl::InvalidArgumentError(
          absl::StrCat("--object ", o.mesh, ": its unit scale must be finite and > 0"));
    }
    std::string name = std::filesystem::path(o.mesh).stem().string();
    if (name.empty()) name = o.class_name;
    for (int k = 2; names.count(name); ++k) name = absl::StrCat(name, "_", k);
    names.insert(name);
    nlohmann::json c = {{"name", name},
                        {"class", o.class_name},
                        {"mesh", Absolute(o.mesh)},
                        {"unit_scale", o.unit_scale.value_or(out.unit_scale)}};
    if (o.track.empty()) {
      c["pose"] = {{"type", "static"}};
    } else {
      c["pose"] = {{"type", "track"}, {"file", Absolute(o.track)}};
    }
    take["colliders"].push_back(c);
    out.notes.push_back(absl::StrCat("collider ", name, ": class ", o.class_name, ", ",
                                     o.track.empty() ? "static" : "tracked by " + o.track));
  }
  out.json = take.dump(2) + "\n";
  return out;
}

absl::StatusOr<HandPlan> PlanHands(const Skeleton& sk, std::optional<Side> hand_side,
                                   const std::array<std::optional<HandRig>, 2>& graft_rigs,
                                   const std::string& source, const std::string& graft_hint) {
  HandPlan plan;
  std::string why;
  for (const HandSearch& s : FindHands(sk, hand_side)) {
    if (s.outcome == HandSearchOutcome::kFound) {
      plan.found.push_back(s);
      plan.notes.push_back(absl::StrCat(SideName(s.side), " hand: wrist ", s.map.wrist, " by ",
                                        s.rule, s.reason.empty() ? "" : " (" + s.reason + ")"));
      continue;
    }
    if (s.outcome == HandSearchOutcome::kRefused) {
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": ", SideName(s.side), " hand refused: ", s.reason,
          hand_side ? "" : " (a one-hand clip: --hand-side left|right gives its side)"));
    }
    if (s.outcome == HandSearchOutcome::kWristOnly) {
      if (!graft_rigs[s.side == Side::kLeft ? 0 : 1]) {
        return absl::UnimplementedError(
            absl::StrCat(source, ": the ", SideName(s.side), " wrist ", s.wrist, " has ",
                         s.finger_chains, " finger chain(s), not five (", s.reason,
                         "), and no hand rig to graft was given (", graft_hint, ")"));
      }
      plan.grafts.push_back(s);
      continue;
    }
    absl::StrAppend(&why, why.empty() ? "" : "; ", SideName(s.side), ": ", s.reason);
  }
  if (plan.found.empty() && plan.grafts.empty()) {
    if (!hand_side && sk.Find("WRIST") >= 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          source, ": a one-hand file whose joint names carry no side (WRIST …): give --hand-side"));
    }
    return absl::NotFoundError(absl::StrCat(source, ": no hand in this skeleton (", why,
                                            "): it has no wrist with five finger chains, e.g. an "
                                            "object track or a non-human skeleton"));
  }
  return plan;
}

absl::StatusOr<GraftedHands> GraftPlannedHands(
    Motion motion, const HandPlan& plan, const std::array<std::optional<HandRig>, 2>& graft_rigs,
    const GraftOptions& graft, const std::array<std::optional<Vec3>, 2>& palm_normals,
    const std::string& source) {
  GraftedHands out;
  out.motion = std::move(motion);
  for (const HandSearch& g : plan.grafts) {
    const int s = g.side == Side::kLeft ? 0 : 1;
    if (!graft_rigs[s]) {
      return absl::FailedPreconditionError(
          absl::StrCat(source, ": no ", SideName(g.side), " hand rig to graft"));
    }
    GraftOptions o = graft;
    o.side = g.side;  // named by its wrist, whatever the rig's side
    if (palm_normals[s]) o.palm_normal = palm_normals[s];
    FS_ASSIGN_OR_RETURN(GraftResult r,
                        WithContext(GraftHand(out.motion, g.wrist, *graft_rigs[s], o),
                                    absl::StrCat(source, ": ", SideName(g.side), " hand")));
    out.motion = std::move(r.motion);
    out.maps.push_back(r.map);
    out.notes.push_back(absl::StrCat(SideName(g.side), " hand: ", r.note));
  }
  return out;
}

}  // namespace fingersynth
