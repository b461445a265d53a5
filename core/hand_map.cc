#include "core/hand_map.h"

#include <algorithm>
#include <nlohmann/json.hpp>
#include <set>

#include "absl/strings/str_join.h"
#include "core/json_util.h"

namespace fingersynth {
namespace {

constexpr std::array<const char*, kNumFingers> kFingerNames = {"thumb", "index", "middle", "ring",
                                                               "pinky"};
constexpr std::array<std::string_view, kNumFingers> kHumanIkFingers = {"Thumb", "Index", "Middle",
                                                                       "Ring", "Pinky"};

HandMap ManipNetMap(Side side) {
  HandMap m;
  m.side = side;
  m.preset = "manipnet";
  m.wrist = "WRIST";
  m.fingers[0] = {"THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE"};
  const std::array<std::string, 4> long_fingers = {"INDEX", "MIDDLE", "RING", "PINKY"};
  for (int f = 1; f < kNumFingers; ++f) {
    const std::string& n = long_fingers[f - 1];
    m.fingers[f] = {n + "_MCP", n + "_PIP_FE", n + "_DIP_FE"};
  }
  return m;
}

HandMap HumanIkMap(const Skeleton& sk, const std::string& prefix, Side side) {
  HandMap m;
  m.side = side;
  const std::string s = side == Side::kLeft ? "Left" : "Right";
  m.wrist = prefix + s + "Hand";
  bool metacarpals = false;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::string base = prefix + s + "Hand" + std::string(kHumanIkFingers[f]);
    m.fingers[f] = {base + "1", base + "2", base + "3"};
    if (sk.Find(base + "4") >= 0) m.tips[f] = base + "4";
    if (sk.Find(prefix + s + "InHand" + std::string(kHumanIkFingers[f])) >= 0) metacarpals = true;
  }
  if (prefix.rfind("mixamorig", 0) == 0) {
    m.preset = "mixamo";
  } else {
    m.preset = metacarpals ? "perception_neuron" : "humanik";
  }
  return m;
}

std::vector<std::string> MissingJoints(const HandMap& m, const Skeleton& sk) {
  std::vector<std::string> missing;
  if (sk.Find(m.wrist) < 0) missing.push_back(m.wrist);
  for (const auto& chain : m.fingers) {
    for (const auto& j : chain) {
      if (sk.Find(j) < 0) missing.push_back(j);
    }
  }
  return missing;
}

// Namespace prefixes in front of "LeftHand"/"RightHand" joints.
std::set<std::string> HumanIkPrefixes(const Skeleton& sk, Side side) {
  const std::string suffix = side == Side::kLeft ? "LeftHand" : "RightHand";
  std::set<std::string> prefixes;
  for (const Joint& j : sk.joints()) {
    if (j.name.size() >= suffix.size() &&
        j.name.compare(j.name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      prefixes.insert(j.name.substr(0, j.name.size() - suffix.size()));
    }
  }
  return prefixes;
}

}  // namespace

const char* SideName(Side s) { return s == Side::kLeft ? "left" : "right"; }
const char* FingerName(int finger) { return kFingerNames.at(finger); }

absl::StatusOr<Side> ParseSide(std::string_view s) {
  if (s == "left" || s == "Left" || s == "L" || s == "l") return Side::kLeft;
  if (s == "right" || s == "Right" || s == "R" || s == "r") return Side::kRight;
  return absl::InvalidArgumentError(
      absl::StrCat("side must be \"left\" or \"right\", got \"", std::string(s), "\""));
}

std::vector<int> ResolvedHand::FingerJoints() const {
  std::vector<int> all;
  for (const auto& chain : fingers) all.insert(all.end(), chain.begin(), chain.end());
  std::sort(all.begin(), all.end());
  return all;
}

absl::StatusOr<ResolvedHand> ResolveHandMap(const HandMap& map, const Skeleton& sk) {
  const std::vector<std::string> missing = MissingJoints(map, sk);
  if (!missing.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("hand map (", map.preset, ", ", SideName(map.side),
                     "): joints not in the skeleton: ", absl::StrJoin(missing, ", ")));
  }
  ResolvedHand r;
  r.side = map.side;
  r.wrist = sk.Find(map.wrist);
  std::set<int> used = {r.wrist};
  std::vector<std::string> problems;
  for (int f = 0; f < kNumFingers; ++f) {
    const auto& names = map.fingers[f];
    const std::string fname(FingerName(f));
    if (names.size() < 2 || names.size() > 5) {
      problems.push_back(absl::StrCat(fname, ": a chain needs 2 to 5 joints, has ", names.size()));
      continue;
    }
    for (size_t i = 0; i < names.size(); ++i) {
      const int j = sk.Find(names[i]);
      if (!used.insert(j).second)
        problems.push_back(absl::StrCat(fname, ": joint ", names[i], " used twice"));
      if (i > 0 && sk.joint(j).parent != r.fingers[f].back()) {
        problems.push_back(
            absl::StrCat(fname, ": ", names[i], " is not a child of ", names[i - 1]));
      }
      r.fingers[f].push_back(j);
    }
    if (!sk.IsAncestor(r.wrist, r.fingers[f].front()) || r.fingers[f].front() == r.wrist) {
      problems.push_back(
          absl::StrCat(fname, ": ", names.front(), " does not hang below the wrist ", map.wrist));
    }
    if (!map.tips[f].empty()) {
      const int t = sk.Find(map.tips[f]);
      if (t < 0) {
        problems.push_back(
            absl::StrCat(fname, ": tip joint ", map.tips[f], " not in the skeleton"));
      } else if (sk.joint(t).parent != r.fingers[f].back()) {
        problems.push_back(
            absl::StrCat(fname, ": tip ", map.tips[f], " is not a child of ", names.back()));
      } else {
        r.tips[f] = t;
      }
    }
  }
  if (!problems.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "hand map (", map.preset, ", ", SideName(map.side), "): ", absl::StrJoin(problems, "; ")));
  }
  return r;
}

absl::StatusOr<HandMap> DetectHandMap(const Skeleton& sk, Side side, bool side_in_names) {
  std::vector<HandMap> complete;
  std::vector<std::string> partial;
  auto consider = [&](const HandMap& m) {
    const std::vector<std::string> missing = MissingJoints(m, sk);
    if (missing.empty()) {
      complete.push_back(m);
    } else if (sk.Find(m.wrist) >= 0) {
      partial.push_back(
          absl::StrCat(m.preset, " (wrist ", m.wrist, ") lacks ", absl::StrJoin(missing, ", ")));
    }
  };
  if (!side_in_names) consider(ManipNetMap(side));
  for (const std::string& prefix : HumanIkPrefixes(sk, side))
    consider(HumanIkMap(sk, prefix, side));
  if (complete.size() == 1) return complete.front();
  if (complete.size() > 1) {
    std::vector<std::string> wrists;
    for (const auto& m : complete) wrists.push_back(m.wrist);
    return absl::InvalidArgumentError(
        absl::StrCat("ambiguous ", SideName(side), " hand: several presets match (",
                     absl::StrJoin(wrists, ", "), "); give an explicit hand map"));
  }
  if (!partial.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("incomplete ", SideName(side),
                                                   " hand: ", absl::StrJoin(partial, "; "),
                                                   "; give an explicit hand map"));
  }
  return absl::NotFoundError(absl::StrCat("no ", SideName(side),
                                          " hand found by the presets (manipnet, mixamo, humanik, "
                                          "perception_neuron); give an explicit hand map"));
}

absl::StatusOr<std::vector<HandMap>> DetectHandMaps(const Skeleton& sk,
                                                    std::optional<Side> single_hand_side) {
  std::vector<HandMap> maps;
  if (single_hand_side) {
    // A one-hand file: ManipNet names, or side-named presets for that side only.
    auto m = DetectHandMap(sk, *single_hand_side, /*side_in_names=*/false);
    if (!m.ok()) return m.status();
    maps.push_back(*m);
    return maps;
  }
  if (sk.Find("WRIST") >= 0) {
    return absl::InvalidArgumentError(
        "the skeleton has a ManipNet-style WRIST joint, whose name carries no side: give the "
        "hand's side");
  }
  std::vector<std::string> errors;
  for (Side side : {Side::kLeft, Side::kRight}) {
    auto m = DetectHandMap(sk, side);
    if (m.ok()) {
      maps.push_back(*m);
    } else if (!absl::IsNotFound(m.status())) {
      return m.status();
    }
  }
  if (maps.empty()) {
    return absl::NotFoundError(
        "no hand found by the presets (manipnet, mixamo, humanik, perception_neuron); give an "
        "explicit hand map");
  }
  return maps;
}

absl::StatusOr<HandMap> ParseHandMapJson(std::string_view text, const std::string& name) {
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(text, name));
  auto field_error = [&](const std::string& field, const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": field '", field, "': ", what));
  };
  if (!j.is_object())
    return absl::InvalidArgumentError(absl::StrCat(name, ": a hand map is a JSON object"));
  for (const auto& [key, value] : j.items()) {
    if (key != "side" && key != "wrist" && key != "fingers" && key != "tips" && key != "$schema") {
      return field_error(key, "unknown field (expected side, wrist, fingers, tips)");
    }
  }
  HandMap m;
  m.preset = "json";
  if (!j.contains("side") || !j["side"].is_string()) return field_error("side", "required string");
  auto side = ParseSide(j["side"].get<std::string>());
  if (!side.ok()) return field_error("side", std::string(side.status().message()));
  m.side = *side;
  if (!j.contains("wrist") || !j["wrist"].is_string())
    return field_error("wrist", "required string");
  m.wrist = j["wrist"].get<std::string>();
  if (!j.contains("fingers") || !j["fingers"].is_object())
    return field_error("fingers", "required object");
  const auto& fingers = j["fingers"];
  for (const auto& [key, value] : fingers.items()) {
    if (std::find(kFingerNames.begin(), kFingerNames.end(), key) == kFingerNames.end()) {
      return field_error("fingers." + key, "unknown finger (thumb, index, middle, ring, pinky)");
    }
  }
  std::vector<std::string> missing;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::string fname(kFingerNames[f]);
    if (!fingers.contains(fname)) {
      missing.push_back(fname);
      continue;
    }
    const auto& chain = fingers[fname];
    if (!chain.is_array())
      return field_error("fingers." + fname, "must be an array of joint names");
    for (size_t i = 0; i < chain.size(); ++i) {
      if (!chain[i].is_string()) {
        return field_error(absl::StrCat("fingers.", fname, "[", i, "]"), "must be a joint name");
      }
      m.fingers[f].push_back(chain[i].get<std::string>());
    }
  }
  if (!missing.empty())
    return field_error("fingers", "missing fingers: " + absl::StrJoin(missing, ", "));
  if (j.contains("tips")) {
    if (!j["tips"].is_object()) return field_error("tips", "must be an object finger → joint name");
    for (const auto& [key, value] : j["tips"].items()) {
      auto it = std::find(kFingerNames.begin(), kFingerNames.end(), key);
      if (it == kFingerNames.end()) return field_error("tips." + key, "unknown finger");
      if (!value.is_string()) return field_error("tips." + key, "must be a joint name");
      m.tips[it - kFingerNames.begin()] = value.get<std::string>();
    }
  }
  return m;
}

std::string HandMapToJson(const HandMap& m) {
  nlohmann::json j;
  j["side"] = std::string(SideName(m.side));
  j["wrist"] = m.wrist;
  for (int f = 0; f < kNumFingers; ++f) {
    j["fingers"][std::string(kFingerNames[f])] = m.fingers[f];
    if (!m.tips[f].empty()) j["tips"][std::string(kFingerNames[f])] = m.tips[f];
  }
  return j.dump(2);
}

}  // namespace fingersynth
