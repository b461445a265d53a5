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

  // Hands.
  const std::array<HandSearch, 2> found = FindHands(sk, options.hand_side);
  std::vector<HandMap> hands;
  std::string why;
  for (const HandSearch& s : found) {
    if (s.outcome == HandSearchOutcome::kFound) {
      hands.push_back(s.map);
      out.notes.push_back(absl::StrCat(SideName(s.side), " hand: wrist ", s.map.wrist, " by ",
                                       s.rule, s.reason.empty() ? "" : " (" + s.reason + ")"));
      continue;
    }
    if (s.outcome == HandSearchOutcome::kRefused) {
      return absl::InvalidArgumentError(absl::StrCat(
          options.bvh, ": ", SideName(s.side), " hand refused: ", s.reason,
          options.hand_side ? "" : " (a one-hand clip: --hand-side left|right gives its side)"));
    }
    if (s.outcome == HandSearchOutcome::kWristOnly) {
      return absl::UnimplementedError(
          absl::StrCat(options.bvh, ": the ", SideName(s.side), " wrist ", s.wrist, " has ",
                       s.finger_chains, " finger chain(s), not five (", s.reason,
                       "); grafting fingers onto a finger-less skeleton is not implemented yet"));
    }
    absl::StrAppend(&why, why.empty() ? "" : "; ", SideName(s.side), ": ", s.reason);
  }
  if (hands.empty()) {
    if (!options.hand_side && sk.Find("WRIST") >= 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          options.bvh,
          ": a one-hand file whose joint names carry no side (WRIST …): give --hand-side"));
    }
    return absl::NotFoundError(absl::StrCat(options.bvh, ": no hand in this skeleton (", why,
                                            "): it has no wrist with five finger chains, e.g. an "
                                            "object track or a non-human skeleton"));
  }

  // Unit.
  if (options.unit_scale) {
    out.unit_scale = *options.unit_scale;
    out.notes.push_back(absl::StrCat("unit: ", out.unit_scale, " m per file unit (given)"));
  } else {
    double length = 0;
    for (const HandMap& h : hands) length += HandLength(sk, h) / hands.size();
    if (!(length > 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(options.bvh,
                       ": the middle finger has zero length, so the unit cannot be inferred: give "
                       "--unit-scale"));
    }
    double best = kInferUnitCandidates[0], best_err = INFINITY;
    for (double c : kInferUnitCandidates) {
      const double err = std::abs(std::log(length * c / kInferHandLengthM));
      if (err < best_err) best = c, best_err = err;
    }
    out.unit_scale = best;
    out.notes.push_back(absl::StrCat("unit: ", best, " m per file unit (inferred: the hand is ",
                                     length,
                                     " file units from the wrist to the middle finger's "
                                     "last joint, ",
                                     length * best, " m at this unit; --unit-scale overrides)"));
  }

  nlohmann::json take;
  take["name"] = out.name;
  take["description"] =
      absl::StrCat("inferred by fingersynth synthesize --bvh from ", Absolute(options.bvh));
  take["unit_scale"] = out.unit_scale;
  take["motions"] = nlohmann::json::array({{{"id", out.name}, {"file", Absolute(options.bvh)}}});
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

}  // namespace fingersynth
