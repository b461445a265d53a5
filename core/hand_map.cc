#include "core/hand_map.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <variant>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "core/json_util.h"

namespace fingersynth {
namespace {

constexpr std::array<const char*, kNumFingers> kFingerNames = {"thumb", "index", "middle", "ring",
                                                               "pinky"};
constexpr std::array<std::string_view, kNumFingers> kHumanIkFingers = {"Thumb", "Index", "Middle",
                                                                       "Ring", "Pinky"};

// ---------------------------------------------------------------------------------------------
// Names.

// Lower-case tokens of a joint name: split at non-alphanumerics, lower→upper case changes, letter
// ↔ digit changes and before the last capital of a capital run ("LHand" → "l", "hand").
std::vector<std::string> NameTokens(std::string_view s) {
  std::vector<std::string> tokens;
  std::string cur;
  auto flush = [&] {
    if (!cur.empty()) tokens.push_back(cur);
    cur.clear();
  };
  auto up = [](char c) { return std::isupper(static_cast<unsigned char>(c)) != 0; };
  auto low = [](char c) { return std::islower(static_cast<unsigned char>(c)) != 0; };
  auto digit = [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; };
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    if (!std::isalnum(static_cast<unsigned char>(c))) {
      flush();
      continue;
    }
    if (!cur.empty()) {
      const char p = s[i - 1];
      const bool boundary = (low(p) && up(c)) || (digit(p) != digit(c)) ||
                            (up(p) && up(c) && i + 1 < s.size() && low(s[i + 1]));
      if (boundary) flush();
    }
    cur += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  flush();
  return tokens;
}

bool HasAnyToken(const std::vector<std::string>& tokens, std::initializer_list<const char*> set) {
  for (const std::string& t : tokens) {
    for (const char* s : set) {
      if (t == s) return true;
    }
  }
  return false;
}

// The side a name's tokens carry ("LeftHand", "hand_l", "DEF-hand.L", "lHand", "Bip01 L Hand"), or
// none when they carry none or both.
std::optional<Side> SideOfName(std::string_view name) {
  const std::vector<std::string> t = NameTokens(name);
  const bool l = HasAnyToken(t, {"left", "l", "lf", "lft"});
  const bool r = HasAnyToken(t, {"right", "r", "rt", "rgt"});
  if (l == r) return std::nullopt;
  return l ? Side::kLeft : Side::kRight;
}

bool IsTipName(std::string_view name) {
  return HasAnyToken(NameTokens(name), {"tip", "end", "nub", "leaf"});
}

// A name that reads as a wrist ("LeftHand", "l_wrist", "hand_r") of `side`, not a finger, IK or
// helper joint.
bool IsWristName(std::string_view name, Side side) {
  const std::vector<std::string> t = NameTokens(name);
  if (!HasAnyToken(t, {"hand", "wrist"})) return false;
  if (HasAnyToken(t,
                  {"thumb",  "index",      "middle", "mid", "ring", "pinky",  "little",  "finger",
                   "carpal", "metacarpal", "palm",   "ik",  "fk",   "ctrl",   "control", "pole",
                   "target", "twist",      "end",    "tip", "nub",  "weapon", "prop"})) {
    return false;
  }
  return SideOfName(name) == side;
}

std::string JoinLimited(const std::vector<std::string>& names, size_t limit = 6) {
  if (names.size() <= limit) return absl::StrJoin(names, ", ");
  std::vector<std::string> head(names.begin(), names.begin() + static_cast<long>(limit));
  return absl::StrCat(absl::StrJoin(head, ", "), ", ... (", names.size(), " in all)");
}

std::string Cm(double metres) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.1f cm", metres * 100);
  return buf;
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

// ---------------------------------------------------------------------------------------------
// Presets.

// One naming convention for one side: names after a namespace prefix.
struct PresetSpec {
  std::string preset;
  std::string wrist;
  std::array<std::vector<std::string>, kNumFingers> chains;
  std::array<size_t, kNumFingers> required = {3, 3, 3, 3, 3};  // leading chain joints required
  std::array<std::string, kNumFingers> tips;                   // optional
  std::vector<std::string> palm;                               // optional palm joints
  std::string preset_with_palm;  // reported instead of `preset` when a palm joint exists
  bool any_prefix = true;        // false: the names exactly (ManipNet)
};

PresetSpec ManipNetSpec() {
  PresetSpec p;
  p.preset = "manipnet";
  p.any_prefix = false;
  p.wrist = "WRIST";
  p.chains[0] = {"THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE"};
  p.required[0] = 4;
  const std::array<std::string, 4> long_fingers = {"INDEX", "MIDDLE", "RING", "PINKY"};
  for (int f = 1; f < kNumFingers; ++f) {
    const std::string& n = long_fingers[f - 1];
    p.chains[f] = {n + "_MCP", n + "_PIP_FE", n + "_DIP_FE"};
  }
  return p;
}

// Every naming convention of one side but ManipNet's.
std::vector<PresetSpec> SidedSpecs(Side side) {
  const bool left = side == Side::kLeft;
  const std::string S = left ? "Left" : "Right";  // side word
  const std::string s = left ? "l" : "r";         // side letter
  const std::string S1 = left ? "L" : "R";
  std::vector<PresetSpec> specs;
  {  // HumanIK family (the preset is refined by prefix and metacarpals in PresetCandidates).
    PresetSpec p;
    p.preset = "humanik";
    p.preset_with_palm = "perception_neuron";
    p.wrist = S + "Hand";
    for (int f = 0; f < kNumFingers; ++f) {
      const std::string base = S + "Hand" + std::string(kHumanIkFingers[f]);
      p.chains[f] = {base + "1", base + "2", base + "3"};
      p.tips[f] = base + "4";
      p.palm.push_back(S + "InHand" + std::string(kHumanIkFingers[f]));
    }
    specs.push_back(p);
  }
  {  // Rokoko's Finger1..5 skeleton.
    PresetSpec p;
    p.preset = "rokoko";
    p.wrist = S + "Hand";
    for (int f = 0; f < kNumFingers; ++f) {
      const std::string base = S + "Finger" + std::to_string(f + 1);
      p.chains[f] =
          f == 0 ? std::vector<std::string>{base + "Metacarpal", base + "Proximal", base + "Distal"}
                 : std::vector<std::string>{base + "Proximal", base + "Medial", base + "Distal"};
      p.tips[f] = base + "Tip";
      if (f > 0) p.palm.push_back(base + "Metacarpal");
    }
    specs.push_back(p);
  }
  {  // Unity humanoid: HumanTrait names with spaces, HumanBodyBones names without.
    const std::array<std::string, kNumFingers> fingers = {"Thumb", "Index", "Middle", "Ring",
                                                          "Little"};
    for (const std::string sep : {" ", ""}) {
      PresetSpec p;
      p.preset = "unity_humanoid";
      p.wrist = S + "Hand";
      for (int f = 0; f < kNumFingers; ++f) {
        const std::string base = S + sep + fingers[f] + sep;
        p.chains[f] = {base + "Proximal", base + "Intermediate", base + "Distal"};
      }
      specs.push_back(p);
    }
    PresetSpec vrm;  // VRM 1.0 humanoid bone names.
    vrm.preset = "vrm";
    const std::string lower = left ? "left" : "right";
    vrm.wrist = lower + "Hand";
    for (int f = 0; f < kNumFingers; ++f) {
      const std::string base = lower + fingers[f];
      vrm.chains[f] =
          f == 0
              ? std::vector<std::string>{base + "Metacarpal", base + "Proximal", base + "Distal"}
              : std::vector<std::string>{base + "Proximal", base + "Intermediate", base + "Distal"};
    }
    specs.push_back(vrm);
  }
  {  // UE4 / UE5 mannequin.
    PresetSpec p;
    p.preset = "ue4_mannequin";
    p.preset_with_palm = "ue5_mannequin";
    p.wrist = "hand_" + s;
    const std::array<std::string, kNumFingers> fingers = {"thumb", "index", "middle", "ring",
                                                          "pinky"};
    for (int f = 0; f < kNumFingers; ++f) {
      p.chains[f] = {fingers[f] + "_01_" + s, fingers[f] + "_02_" + s, fingers[f] + "_03_" + s};
      p.tips[f] = fingers[f] + "_04_leaf_" + s;
      if (f > 0) p.palm.push_back(fingers[f] + "_metacarpal_" + s);
    }
    specs.push_back(p);
  }
  {  // 3ds Max Biped, with spaces or underscores.
    for (const std::string sep : {" ", "_"}) {
      PresetSpec p;
      p.preset = "biped";
      const std::string pre = sep + S1 + sep;
      p.wrist = pre + "Hand";
      for (int f = 0; f < kNumFingers; ++f) {
        const std::string base = pre + "Finger" + std::to_string(f);
        p.chains[f] = {base, base + "1", base + "2"};
        p.required[f] = 2;
        p.tips[f] = base + "Nub";
      }
      specs.push_back(p);
    }
  }
  {  // Daz Genesis.
    PresetSpec p;
    p.preset = "daz_genesis";
    p.wrist = s + "Hand";
    const std::array<std::string, kNumFingers> fingers = {"Thumb", "Index", "Mid", "Ring", "Pinky"};
    for (int f = 0; f < kNumFingers; ++f) {
      p.chains[f] = {s + fingers[f] + "1", s + fingers[f] + "2", s + fingers[f] + "3"};
    }
    for (int c = 1; c <= 4; ++c) p.palm.push_back(s + "Carpal" + std::to_string(c));
    specs.push_back(p);
  }
  {  // Blender Rigify deform bones.
    PresetSpec p;
    p.preset = "rigify";
    p.wrist = "DEF-hand." + S1;
    const std::array<std::string, kNumFingers> fingers = {"thumb", "f_index", "f_middle", "f_ring",
                                                          "f_pinky"};
    for (int f = 0; f < kNumFingers; ++f) {
      const std::string base = "DEF-" + fingers[f] + ".0";
      p.chains[f] = {base + "1." + S1, base + "2." + S1, base + "3." + S1};
    }
    for (int c = 1; c <= 4; ++c) p.palm.push_back("DEF-palm.0" + std::to_string(c) + "." + S1);
    specs.push_back(p);
  }
  {  // SEG-style numbered fingers, the base numbered N or N0, under <S>Wrist or <S>Hand.
    for (const std::string wrist : {"Wrist", "Hand"}) {
      for (const std::string zero : {"", "0"}) {
        PresetSpec p;
        p.preset = "seg";
        p.wrist = S + wrist;
        for (int f = 0; f < kNumFingers; ++f) {
          const std::string base = S + "Finger" + std::to_string(f);
          p.chains[f] = {base + zero, base + "1", base + "2"};
        }
        specs.push_back(p);
      }
    }
  }
  return specs;
}

struct PresetMatch {
  HandMap map;
  std::vector<std::string> missing;  // required joints not in the skeleton
  int finger_joints = 0;             // chain joints that exist
};

// The map a spec gives with a prefix.
PresetMatch ApplySpec(const PresetSpec& spec, const std::string& prefix, Side side,
                      const Skeleton& sk) {
  PresetMatch m;
  m.map.side = side;
  m.map.preset = spec.preset;
  m.map.wrist = prefix + spec.wrist;
  if (sk.Find(m.map.wrist) < 0) m.missing.push_back(m.map.wrist);
  for (int f = 0; f < kNumFingers; ++f) {
    for (size_t i = 0; i < spec.chains[f].size(); ++i) {
      const std::string name = prefix + spec.chains[f][i];
      const bool exists = sk.Find(name) >= 0;
      if (exists) ++m.finger_joints;
      if (i < spec.required[f]) {
        m.map.fingers[f].push_back(name);
        if (!exists) m.missing.push_back(name);
      } else if (exists && m.map.fingers[f].size() == i) {
        m.map.fingers[f].push_back(name);  // an optional joint continuing the chain
      }
    }
    // A tip must continue the chain as built: a child of its last joint.
    if (!spec.tips[f].empty() && !m.map.fingers[f].empty()) {
      const int t = sk.Find(prefix + spec.tips[f]);
      const int last = sk.Find(m.map.fingers[f].back());
      if (t >= 0 && last >= 0 && sk.joint(t).parent == last) m.map.tips[f] = prefix + spec.tips[f];
    }
  }
  bool palm = false;
  for (const std::string& p : spec.palm) palm = palm || sk.Find(prefix + p) >= 0;
  if (palm && !spec.preset_with_palm.empty()) m.map.preset = spec.preset_with_palm;
  if (spec.preset == "humanik" && prefix.rfind("mixamorig", 0) == 0) m.map.preset = "mixamo";
  return m;
}

// Prefixes in front of joints whose name ends with `suffix`.
std::set<std::string> Prefixes(const Skeleton& sk, const std::string& suffix) {
  std::set<std::string> prefixes;
  for (const Joint& j : sk.joints()) {
    if (j.name.size() >= suffix.size() &&
        j.name.compare(j.name.size() - suffix.size(), suffix.size(), suffix) == 0) {
      prefixes.insert(j.name.substr(0, j.name.size() - suffix.size()));
    }
  }
  return prefixes;
}

struct PresetSearch {
  std::vector<HandMap> complete;
  std::vector<PresetMatch> partial;  // wrist and some finger joints exist, not all
  std::vector<std::pair<std::string, std::string>> wrists;  // (wrist, preset) of every match
};

PresetSearch SearchPresets(const Skeleton& sk, Side side, bool manipnet) {
  PresetSearch out;
  std::vector<PresetSpec> specs = SidedSpecs(side);
  if (manipnet) specs.insert(specs.begin(), ManipNetSpec());
  for (const PresetSpec& spec : specs) {
    const std::set<std::string> prefixes =
        spec.any_prefix ? Prefixes(sk, spec.wrist) : std::set<std::string>{""};
    for (const std::string& prefix : prefixes) {
      PresetMatch m = ApplySpec(spec, prefix, side, sk);
      if (sk.Find(m.map.wrist) < 0) continue;
      out.wrists.emplace_back(m.map.wrist, m.map.preset);
      if (m.missing.empty()) {
        const bool duplicate = std::any_of(
            out.complete.begin(), out.complete.end(),
            [&](const HandMap& c) { return c.wrist == m.map.wrist && c.fingers == m.map.fingers; });
        if (!duplicate) out.complete.push_back(m.map);
      } else if (m.finger_joints > 0) {
        out.partial.push_back(m);
      }
    }
  }
  return out;
}

std::string PartialText(const std::vector<PresetMatch>& partial) {
  std::vector<std::string> parts;
  for (const PresetMatch& m : partial) {
    parts.push_back(
        absl::StrCat(m.map.preset, " (wrist ", m.map.wrist, ") lacks ", JoinLimited(m.missing)));
  }
  return absl::StrJoin(parts, "; ");
}

// ---------------------------------------------------------------------------------------------
// Structural rule.

std::vector<Vec3> RestPositions(const Skeleton& sk) {
  std::vector<Vec3> p(sk.num_joints());
  for (int i = 0; i < sk.num_joints(); ++i) {
    const Joint& j = sk.joint(i);
    p[i] = j.parent >= 0 ? p[j.parent] + j.offset : j.offset;
  }
  return p;
}

// A maximal single-child path ending at a leaf, below `palm` (joints where runs branch, between
// the start joint and the run).
struct Run {
  std::vector<int> palm;
  std::vector<int> joints;
};

void CollectRuns(const Skeleton& sk, int first, std::vector<int> palm, std::vector<Run>* out) {
  Run run;
  run.palm = palm;
  int x = first;
  run.joints.push_back(x);
  while (true) {
    const std::vector<int>& kids = sk.children(x);
    if (kids.empty()) break;
    std::vector<int> inner;  // children that are not leaves
    for (int c : kids) {
      if (!sk.children(c).empty()) inner.push_back(c);
    }
    if (inner.empty()) {
      if (kids.size() != 1) break;  // several leaf children (helpers): the run ends at x
      x = kids[0];
    } else if (inner.size() == 1) {
      x = inner[0];  // leaf siblings are helpers
    } else {
      // x branches: it and the run so far are palm.
      palm.insert(palm.end(), run.joints.begin(), run.joints.end());
      for (int c : kids) CollectRuns(sk, c, palm, out);
      return;
    }
    run.joints.push_back(x);
  }
  out->push_back(std::move(run));
}

struct RunsBelow {
  std::vector<Run> chains;  // runs of two or more joints
  std::vector<Run> stubs;   // single-joint runs
  int children_with_chains = 0;
};

RunsBelow AnalyzeRuns(const Skeleton& sk, int wrist) {
  RunsBelow r;
  for (int c : sk.children(wrist)) {
    std::vector<Run> runs;
    CollectRuns(sk, c, {}, &runs);
    bool any = false;
    for (Run& run : runs) {
      if (run.joints.size() >= 2) {
        r.chains.push_back(std::move(run));
        any = true;
      } else {
        r.stubs.push_back(std::move(run));
      }
    }
    if (any) ++r.children_with_chains;
  }
  return r;
}

std::string RunText(const Skeleton& sk, const Run& run) {
  const std::string& a = sk.joint(run.joints.front()).name;
  if (run.joints.size() == 1) return a;
  return absl::StrCat(a, "→", sk.joint(run.joints.back()).name, " (", run.joints.size(), ")");
}

// Best-fit line through points: centroid and unit direction (any unit vector if degenerate).
void FitLine(const std::vector<Vec3>& pts, Vec3* centre, Vec3* dir) {
  Vec3 c = Vec3::Zero();
  for (const Vec3& p : pts) c += p;
  c /= static_cast<double>(pts.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Vec3& p : pts) cov += (p - c) * (p - c).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  *centre = c;
  *dir = es.eigenvectors().col(2);  // largest eigenvalue
  if (!dir->allFinite() || dir->norm() < 0.5) *dir = Vec3::UnitX();
}

double DistanceToLine(const Vec3& p, const Vec3& c, const Vec3& d) {
  const Vec3 v = p - c;
  return (v - v.dot(d) * d).norm();
}

// A hand the structural rule accepted, with what the side rule needs.
struct FoundHand {
  int wrist = -1;
  std::array<std::vector<int>, kNumFingers> chains;
  std::array<int, kNumFingers> tips = {-1, -1, -1, -1, -1};
  std::vector<int> palm;
  Vec3 toward_thumb = Vec3::Zero();  // unit cross-palm axis, pointing to the thumb's side
  std::string evidence;              // thumb and order
  std::optional<Side> side;
  std::string side_evidence;
  bool has_body = false;  // the wrist hangs below a branching joint (a body)
};

// The end point of a chain: its tip joint, the last joint's End Site, or the last joint.
Vec3 ChainEnd(const Skeleton& sk, const std::vector<Vec3>& P, const std::vector<int>& chain,
              int tip) {
  if (tip >= 0) return P[tip];
  const Joint& last = sk.joint(chain.back());
  if (last.end_site && last.end_site->norm() > 0) return P[chain.back()] + *last.end_site;
  return P[chain.back()];
}

double ChainLength(const Skeleton& sk, const std::vector<Vec3>& P, const std::vector<int>& chain,
                   int tip) {
  double l = 0;
  for (size_t i = 1; i < chain.size(); ++i) l += (P[chain[i]] - P[chain[i - 1]]).norm();
  return l + (ChainEnd(sk, P, chain, tip) - P[chain.back()]).norm();
}

bool HasRotation(const Joint& j) {
  return std::any_of(j.channels.begin(), j.channels.end(), IsRotation);
}

// Evaluates a joint with exactly five chains below it. Returns the hand, or why it is not one.
std::variant<FoundHand, std::string> EvaluateHand(const Skeleton& sk, const std::vector<Vec3>& P,
                                                  int wrist, const std::vector<Run>& runs) {
  const std::string& wname = sk.joint(wrist).name;
  auto refuse = [&](const std::string& why) {
    return std::variant<FoundHand, std::string>(absl::StrCat(wname, ": ", why));
  };
  // Points of every run (joints and a non-zero End Site), their centroids and lengths.
  std::vector<Vec3> centroid(5);
  std::vector<double> run_length(5);
  for (int i = 0; i < 5; ++i) {
    std::vector<Vec3> pts;
    for (int j : runs[i].joints) pts.push_back(P[j]);
    const Joint& last = sk.joint(runs[i].joints.back());
    if (last.end_site && last.end_site->norm() > 0) pts.push_back(pts.back() + *last.end_site);
    Vec3 c = Vec3::Zero();
    double len = 0;
    for (size_t k = 0; k < pts.size(); ++k) {
      c += pts[k];
      if (k > 0) len += (pts[k] - pts[k - 1]).norm();
    }
    centroid[i] = c / static_cast<double>(pts.size());
    run_length[i] = len;
  }
  std::vector<double> sorted = run_length;
  std::sort(sorted.begin(), sorted.end());
  const double scale = sorted[2];
  if (!(scale > 1e-9)) return refuse("its chains have zero length (zero rest offsets)");

  // Thumb: the chain farthest from the line through the other four, relative to their scatter.
  std::vector<double> score(5), dist(5);
  for (int i = 0; i < 5; ++i) {
    std::vector<Vec3> others;
    for (int k = 0; k < 5; ++k) {
      if (k != i) others.push_back(centroid[k]);
    }
    Vec3 c, d;
    FitLine(others, &c, &d);
    double ss = 0;
    for (const Vec3& p : others) ss += std::pow(DistanceToLine(p, c, d), 2);
    const double rms = std::sqrt(ss / 4);
    dist[i] = DistanceToLine(centroid[i], c, d);
    score[i] = dist[i] / (rms + 0.05 * scale);
  }
  std::vector<int> by_score = {0, 1, 2, 3, 4};
  std::sort(by_score.begin(), by_score.end(), [&](int a, int b) { return score[a] > score[b]; });
  const int thumb = by_score[0];
  if (score[thumb] < 2 || score[thumb] < 1.5 * score[by_score[1]]) {
    return refuse(absl::StrFormat(
        "no chain stands apart as a thumb (best %s, %.1f times the others' scatter; next %.1f)",
        sk.joint(runs[thumb].joints.front()).name, score[thumb], score[by_score[1]]));
  }

  FoundHand h;
  h.wrist = wrist;
  std::array<std::vector<int>, kNumFingers> chain;
  std::array<std::vector<int>, kNumFingers> palm;
  std::vector<int> longs;
  for (int i = 0; i < 5; ++i) {
    if (i != thumb) longs.push_back(i);
  }
  // Chains in run order for now: slot 0 the thumb, 1..4 the long fingers (ordered below).
  std::array<int, kNumFingers> run_of = {thumb, longs[0], longs[1], longs[2], longs[3]};
  std::array<int, kNumFingers> tip = {-1, -1, -1, -1, -1};
  for (int f = 0; f < kNumFingers; ++f) {
    chain[f] = runs[run_of[f]].joints;
    palm[f] = runs[run_of[f]].palm;
    // Leaves without rotation channels or named as tips.
    const Joint& last = sk.joint(chain[f].back());
    if (chain[f].size() > 2 && (!HasRotation(last) || IsTipName(last.name))) {
      tip[f] = chain[f].back();
      chain[f].pop_back();
    }
  }
  int long_tips = 0;
  for (int f = 1; f < kNumFingers; ++f) {
    std::vector<int>& c = chain[f];
    if (c.size() >= 4) {
      const int parent = sk.joint(c[0]).parent;
      const double seg0 = (P[c[0]] - P[parent]).norm(), seg1 = (P[c[1]] - P[c[0]]).norm();
      if (seg0 < seg1) {  // c[0] is a metacarpal joint
        palm[f].push_back(c[0]);
        c.erase(c.begin());
      }
    }
    if (tip[f] < 0 && c.size() >= 4 && sk.children(c.back()).empty()) {
      tip[f] = c.back();
      c.pop_back();
    }
    if (tip[f] >= 0) ++long_tips;
  }
  if (tip[0] < 0 && long_tips >= 3 && chain[0].size() >= 4 &&
      sk.children(chain[0].back()).empty()) {
    tip[0] = chain[0].back();
    chain[0].pop_back();
  }
  for (int f = 0; f < kNumFingers; ++f) {
    if (chain[f].size() < 2 || chain[f].size() > 5) {
      return refuse(absl::StrCat("the chain from ", sk.joint(chain[f].front()).name, " has ",
                                 chain[f].size(), " joints (a finger has 2 to 5)"));
    }
  }

  // A hand-like fan.
  std::array<Vec3, kNumFingers> base, end, dir;
  std::array<double, kNumFingers> length;
  for (int f = 0; f < kNumFingers; ++f) {
    base[f] = P[chain[f].front()];
    end[f] = ChainEnd(sk, P, chain[f], tip[f]);
    length[f] = ChainLength(sk, P, chain[f], tip[f]);
    dir[f] = end[f] - base[f];
    if (!(dir[f].norm() > 1e-9)) {
      return refuse(
          absl::StrCat("the chain from ", sk.joint(chain[f].front()).name, " has zero length"));
    }
    dir[f].normalize();
  }
  Vec3 mean_dir = Vec3::Zero();
  for (int f = 1; f < kNumFingers; ++f) mean_dir += dir[f];
  if (mean_dir.norm() < 1e-6) return refuse("the four fingers point in opposite directions");
  mean_dir.normalize();
  double worst = 0;
  for (int f = 1; f < kNumFingers; ++f) {
    worst = std::max(worst, std::acos(std::clamp(dir[f].dot(mean_dir), -1.0, 1.0)) * kRadToDeg);
  }
  if (worst > 35) {
    return refuse(absl::StrFormat(
        "not a hand: its chains spread %.0f° from their mean direction (fingers at rest: 35° at "
        "most)",
        worst));
  }
  for (int f = 0; f < kNumFingers; ++f) {
    if ((end[f] - P[wrist]).norm() <= (base[f] - P[wrist]).norm()) {
      return refuse(absl::StrCat("not a hand: the chain from ", sk.joint(chain[f].front()).name,
                                 " points back toward it"));
    }
  }
  Vec3 mean_base = Vec3::Zero();
  for (int f = 1; f < kNumFingers; ++f) mean_base += base[f] / 4;
  std::vector<double> long_len = {length[1], length[2], length[3], length[4]};
  std::sort(long_len.begin(), long_len.end());
  const double median_len = (long_len[1] + long_len[2]) / 2;
  if (!(long_len[0] > 0) || long_len[3] > 2.5 * long_len[0]) {
    return refuse(absl::StrFormat(
        "not a hand: its finger chains' lengths differ by a factor %.1f (2.5 at most)",
        long_len[0] > 0 ? long_len[3] / long_len[0] : 0.0));
  }
  if (length[0] < 0.3 * median_len || length[0] > 2.5 * median_len) {
    return refuse(absl::StrFormat("not a hand: the thumb is %.1f times the fingers' length",
                                  length[0] / median_len));
  }
  double spread = 0;
  for (int a = 0; a < kNumFingers; ++a) {
    for (int b = a + 1; b < kNumFingers; ++b) spread = std::max(spread, (base[a] - base[b]).norm());
  }
  if (spread > 1.5 * long_len[3]) {
    return refuse(absl::StrCat("not a hand: its chains start ", Cm(spread),
                               " apart, far for fingers of ", Cm(long_len[3])));
  }
  double palm_length = 0;
  for (int f = 1; f < kNumFingers; ++f) palm_length += (base[f] - P[wrist]).norm() / 4;
  if (palm_length < 0.35 * median_len) {
    return refuse(absl::StrCat("not a hand: its chains start ", Cm(palm_length),
                               " from it, no palm for chains of ", Cm(median_len)));
  }
  const Vec3 palm_dir = mean_base - P[wrist];
  if (palm_dir.normalized().dot(mean_dir) < 0.5) {
    return refuse("not a hand: the fingers do not continue the palm (more than 60° off)");
  }

  // Order across the palm: the four bases seen along the fingers.
  auto across = [&](const std::array<Vec3, kNumFingers>& pts, Vec3* axis, double* extent) {
    std::vector<Vec3> q;
    for (int f = 1; f < kNumFingers; ++f) q.push_back(pts[f] - pts[f].dot(mean_dir) * mean_dir);
    Vec3 c;
    FitLine(q, &c, axis);
    *axis = (*axis - axis->dot(mean_dir) * mean_dir).normalized();
    double lo = 1e300, hi = -1e300;
    for (const Vec3& p : q) {
      lo = std::min(lo, (p - c).dot(*axis));
      hi = std::max(hi, (p - c).dot(*axis));
    }
    *extent = hi - lo;
    return c;
  };
  Vec3 axis;
  double extent;
  std::array<Vec3, kNumFingers> order_pts = base;
  Vec3 centre = across(order_pts, &axis, &extent);
  if (!(extent > 0.05 * scale)) {
    order_pts = end;  // the bases coincide: order by the ends
    centre = across(order_pts, &axis, &extent);
  }
  if (!(extent > 0.05 * scale) || !axis.allFinite()) {
    return refuse("its four fingers lie at one place across the palm; they cannot be ordered");
  }
  auto coord = [&](const Vec3& p) {
    const Vec3 q = p - p.dot(mean_dir) * mean_dir;
    return (q - centre).dot(axis);
  };
  double thumb_side = coord(base[0]);
  if (std::abs(thumb_side) < 0.1 * extent) {
    thumb_side = coord(centroid[thumb]);
  }
  if (std::abs(thumb_side) < 0.1 * extent) {
    return refuse("the thumb sits in the middle of the palm; its side cannot be told");
  }
  if (thumb_side < 0) axis = -axis;
  std::array<int, 4> order = {1, 2, 3, 4};
  std::sort(order.begin(), order.end(),
            [&](int a, int b) { return coord(order_pts[a]) > coord(order_pts[b]); });
  for (int k = 0; k + 1 < 4; ++k) {
    const double gap = std::abs(coord(order_pts[order[k]]) - coord(order_pts[order[k + 1]]));
    if (gap < 0.02 * scale) {
      return refuse(absl::StrCat("fingers from ", sk.joint(chain[order[k]].front()).name, " and ",
                                 sk.joint(chain[order[k + 1]].front()).name,
                                 " lie at one place across the palm; they cannot be ordered"));
    }
  }
  h.toward_thumb = axis;
  h.chains[0] = chain[0];
  h.tips[0] = tip[0];
  h.palm = palm[0];
  for (int k = 0; k < 4; ++k) {
    h.chains[k + 1] = chain[order[k]];
    h.tips[k + 1] = tip[order[k]];
    h.palm.insert(h.palm.end(), palm[order[k]].begin(), palm[order[k]].end());
  }
  std::sort(h.palm.begin(), h.palm.end());
  h.palm.erase(std::unique(h.palm.begin(), h.palm.end()), h.palm.end());
  std::vector<std::string> order_names;
  for (int f = 1; f < kNumFingers; ++f) order_names.push_back(sk.joint(h.chains[f].front()).name);
  h.evidence = absl::StrFormat(
      "thumb %s (its chain lies %s off the line of the other four, %.1f times their scatter); "
      "index to pinky across the palm from the thumb's side: %s",
      sk.joint(h.chains[0].front()).name, Cm(dist[thumb]), score[thumb],
      absl::StrJoin(order_names, ", "));
  return h;
}

// Nearest proper ancestor with two or more children that are not leaves (the chest of an arm), or
// -1.
int BranchAbove(const Skeleton& sk, int j) {
  for (int a = sk.joint(j).parent; a >= 0; a = sk.joint(a).parent) {
    int inner = 0;
    for (int c : sk.children(a)) inner += sk.children(c).empty() ? 0 : 1;
    if (inner >= 2) return a;
  }
  return -1;
}

int RootOf(const Skeleton& sk, int j) {
  while (sk.joint(j).parent >= 0) j = sk.joint(j).parent;
  return j;
}

int CommonAncestor(const Skeleton& sk, int a, int b) {
  for (int x = a; x >= 0; x = sk.joint(x).parent) {
    if (sk.IsAncestor(x, b)) return x;
  }
  return -1;
}

// Side from the names of the wrist, its fingers and its arm.
void SideFromNames(const Skeleton& sk, FoundHand* h) {
  std::vector<int> joints = {h->wrist};
  for (const auto& c : h->chains) joints.insert(joints.end(), c.begin(), c.end());
  joints.insert(joints.end(), h->palm.begin(), h->palm.end());
  const int chest = BranchAbove(sk, h->wrist);
  for (int a = sk.joint(h->wrist).parent; a >= 0 && a != chest; a = sk.joint(a).parent) {
    joints.push_back(a);
  }
  int votes[2] = {0, 0};
  std::string example[2];
  for (int j : joints) {
    const std::optional<Side> s = SideOfName(sk.joint(j).name);
    if (!s) continue;
    const int k = *s == Side::kLeft ? 0 : 1;
    if (votes[k]++ == 0) example[k] = sk.joint(j).name;
  }
  if (votes[0] == votes[1]) return;
  const int k = votes[0] > votes[1] ? 0 : 1;
  h->side = k == 0 ? Side::kLeft : Side::kRight;
  h->side_evidence = absl::StrCat(SideName(*h->side), " by its names (", example[k], ", ", votes[k],
                                  " of ", votes[0] + votes[1], " sided names)");
}

// Side from the wrist's place in the body, for hands whose names carry none.
void SidesFromBody(const Skeleton& sk, const std::vector<Vec3>& P, std::vector<FoundHand>* hands) {
  if (hands->empty()) return;
  int chest = -1;
  if (hands->size() == 2) {
    chest = CommonAncestor(sk, (*hands)[0].wrist, (*hands)[1].wrist);
  } else {
    chest = BranchAbove(sk, (*hands)[0].wrist);
  }
  for (FoundHand& h : *hands) h.has_body = chest >= 0;
  auto undetermined = [&](const std::string& why) {
    for (FoundHand& h : *hands) {
      if (!h.side) h.side_evidence = "side unknown: " + why;
    }
  };
  if (chest < 0) return undetermined("no side in the names and no body around the wrist");
  const int root = RootOf(sk, chest);
  Vec3 up = P[chest] - P[root];
  std::string up_text = absl::StrCat("up from ", sk.joint(root).name, " to ", sk.joint(chest).name);
  if (!(up.norm() > 1e-9)) {
    up = Vec3::UnitY();
    up_text = "+Y taken as up (the body gives none)";
  }
  up.normalize();
  Vec3 forward = Vec3::Zero();
  for (const FoundHand& h : *hands) forward += h.toward_thumb;
  forward -= forward.dot(up) * up;
  if (forward.norm() < 0.5 * static_cast<double>(hands->size())) {
    return undetermined(
        absl::StrCat("no side in the names, and the thumbs do not point one way in the rest pose (",
                     up_text, ")"));
  }
  forward.normalize();
  const Vec3 left = up.cross(forward);
  for (FoundHand& h : *hands) {
    if (h.side) continue;
    const Vec3 d = P[h.wrist] - P[chest];
    const double s = d.dot(left);
    if (!(std::abs(s) >= 0.3 * d.norm()) || d.norm() < 1e-9) {
      h.side_evidence = absl::StrCat("side unknown: no side in the names, and the wrist is not to ",
                                     "one side of ", sk.joint(chest).name, " (", up_text,
                                     ", forward toward the thumbs)");
      continue;
    }
    h.side = s > 0 ? Side::kLeft : Side::kRight;
    h.side_evidence =
        absl::StrCat(SideName(*h.side), " by position: the wrist is ", Cm(std::abs(s)), " to the ",
                     SideName(*h.side), " of ", sk.joint(chest).name, " (", up_text,
                     ", forward toward the thumbs)");
  }
  // Two hands by position on one side: neither can be trusted.
  if (hands->size() == 2 && (*hands)[0].side && (*hands)[0].side == (*hands)[1].side) {
    for (FoundHand& h : *hands) {
      if (h.side_evidence.find("by position") != std::string::npos) {
        h.side.reset();
        h.side_evidence = "side unknown: both hands are on one side by position";
      }
    }
  }
}

struct StructuralResult {
  std::vector<FoundHand> hands;
  std::string summary;
};

StructuralResult SearchStructure(const Skeleton& sk) {
  StructuralResult out;
  if (sk.num_joints() == 0) {
    out.summary = "the skeleton has no joints";
    return out;
  }
  const std::vector<Vec3> P = RestPositions(sk);
  std::vector<std::string> refused;
  std::vector<FoundHand> found;
  int most = 0;
  std::string most_at;
  for (int j = 0; j < sk.num_joints(); ++j) {
    if (sk.children(j).size() < 2) continue;
    const RunsBelow r = AnalyzeRuns(sk, j);
    if (r.children_with_chains < 2) continue;
    const int n = static_cast<int>(r.chains.size());
    if (n != 5) {
      if (n < 5 && n > most) most = n, most_at = sk.joint(j).name;
      // A hand with an extra chain (a prop, a sixth finger) is reported; a body's root is not.
      const long near = std::count_if(r.chains.begin(), r.chains.end(),
                                      [](const Run& run) { return run.palm.size() <= 1; });
      if (n > 5 && n <= 7 && near > 5) {
        refused.push_back(absl::StrCat(sk.joint(j).name, ": ", n, " chains, a hand has five"));
      }
      continue;
    }
    auto e = EvaluateHand(sk, P, j, r.chains);
    if (std::holds_alternative<std::string>(e)) {
      refused.push_back(std::get<std::string>(e));
    } else {
      found.push_back(std::get<FoundHand>(std::move(e)));
    }
  }
  if (found.size() > 2) {
    std::vector<std::string> names;
    for (const FoundHand& h : found) names.push_back(sk.joint(h.wrist).name);
    refused.push_back(absl::StrCat(found.size(), " joints look like hands (", JoinLimited(names),
                                   "): a skeleton has two at most, so none is taken"));
    found.clear();
  }
  for (FoundHand& h : found) SideFromNames(sk, &h);
  SidesFromBody(sk, P, &found);
  out.hands = std::move(found);
  std::vector<std::string> parts;
  if (out.hands.empty() && refused.empty()) {
    parts.push_back(most > 0 ? absl::StrCat("no joint branches into five finger chains (the most: ",
                                            most_at, " with ", most, ")")
                             : "no joint branches into five finger chains");
  }
  if (!refused.empty()) parts.push_back(absl::StrJoin(refused, "; "));
  out.summary = absl::StrJoin(parts, "; ");
  return out;
}

HandMap MapOf(const Skeleton& sk, const FoundHand& h, Side side) {
  HandMap m;
  m.side = side;
  m.preset = "structural";
  m.wrist = sk.joint(h.wrist).name;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int j : h.chains[f]) m.fingers[f].push_back(sk.joint(j).name);
    if (h.tips[f] >= 0) m.tips[f] = sk.joint(h.tips[f]).name;
  }
  return m;
}

// Preset joints of an incomplete preset that the structural hand puts in another finger.
std::vector<std::string> Contradictions(const Skeleton& sk, const FoundHand& h,
                                        const std::vector<PresetMatch>& partial) {
  std::vector<std::string> out;
  std::map<int, int> finger_of;
  for (int f = 0; f < kNumFingers; ++f) {
    for (int j : h.chains[f]) finger_of[j] = f;
    if (h.tips[f] >= 0) finger_of[h.tips[f]] = f;
  }
  for (const PresetMatch& m : partial) {
    if (sk.Find(m.map.wrist) != h.wrist) continue;
    for (int f = 0; f < kNumFingers; ++f) {
      for (const std::string& name : m.map.fingers[f]) {
        const auto it = finger_of.find(sk.Find(name));
        if (it != finger_of.end() && it->second != f) {
          out.push_back(absl::StrCat(name, " (", FingerName(f), " by its name) is the ",
                                     FingerName(it->second), " by position"));
        }
      }
    }
  }
  return out;
}

enum class SideMode {
  kOneHandFile,   // the caller's side is the hand's (ManipNet-style files)
  kPreferNames,   // the skeleton's side; a lone hand without a body takes the caller's side
  kSkeletonOnly,  // the skeleton's side only (both sides searched)
};

HandSearch Search(const Skeleton& sk, Side side, SideMode mode, const StructuralResult& st) {
  HandSearch r;
  r.side = side;
  const std::string sname = SideName(side);
  const PresetSearch ps = SearchPresets(sk, side, mode == SideMode::kOneHandFile);
  if (ps.complete.size() > 1) {
    std::vector<std::string> wrists;
    for (const auto& m : ps.complete) wrists.push_back(absl::StrCat(m.wrist, " (", m.preset, ")"));
    r.outcome = HandSearchOutcome::kRefused;
    r.rule = ps.complete[0].preset;
    r.reason = absl::StrCat("ambiguous ", sname, " hand: several presets match (",
                            absl::StrJoin(wrists, ", "), "); give an explicit hand map");
    return r;
  }
  if (ps.complete.size() == 1) {
    const HandMap& m = ps.complete[0];
    r.rule = m.preset;
    r.wrist = m.wrist;
    auto resolved = ResolveHandMap(m, sk);
    if (!resolved.ok()) {
      r.outcome = HandSearchOutcome::kRefused;
      r.reason = std::string(resolved.status().message());
      return r;
    }
    r.outcome = HandSearchOutcome::kFound;
    r.map = m;
    r.map.detection = absl::StrCat("named by the ", m.preset, " convention");
    r.reason = r.map.detection;
    r.finger_chains = kNumFingers;
    return r;
  }
  std::vector<std::string> notes;
  notes.push_back(ps.partial.empty() ? absl::StrCat("presets: none names a ", sname, " hand")
                                     : absl::StrCat("presets: ", PartialText(ps.partial)));

  // The structural rule.
  std::vector<const FoundHand*> same, unknown, other;
  for (const FoundHand& h : st.hands) {
    (h.side ? (*h.side == side ? same : other) : unknown).push_back(&h);
  }
  const FoundHand* pick = nullptr;
  std::string side_note;
  if (mode == SideMode::kOneHandFile && st.hands.size() == 1 && other.empty()) {
    pick = &st.hands[0];
    side_note = absl::StrCat(sname, " from the caller (a one-hand file)");
  } else if (same.size() == 1) {
    pick = same[0];
    side_note = pick->side_evidence;
  } else if (same.size() > 1) {
    std::vector<std::string> names;
    for (const FoundHand* h : same) names.push_back(sk.joint(h->wrist).name);
    r.outcome = HandSearchOutcome::kRefused;
    r.rule = "structural";
    r.reason = absl::StrCat("ambiguous ", sname, " hand: the structural rule finds several (",
                            absl::StrJoin(names, ", "), "); give an explicit hand map");
    return r;
  } else if (mode == SideMode::kPreferNames && st.hands.size() == 1 && unknown.size() == 1 &&
             !unknown[0]->has_body) {
    pick = unknown[0];
    side_note = absl::StrCat(sname, " from the caller (", pick->side_evidence, ")");
  } else if (!unknown.empty()) {
    std::vector<std::string> names;
    for (const FoundHand* h : unknown) {
      names.push_back(absl::StrCat(sk.joint(h->wrist).name, ": ", h->side_evidence));
    }
    r.outcome = HandSearchOutcome::kRefused;
    r.rule = "structural";
    r.wrist = sk.joint(unknown[0]->wrist).name;
    r.reason =
        absl::StrCat(absl::StrJoin(notes, "; "), "; structural: hand-like joints whose side ",
                     "cannot be told (", absl::StrJoin(names, "; "),
                     "); give the side with an explicit hand map");
    return r;
  }
  if (pick != nullptr) {
    r.rule = "structural";
    r.wrist = sk.joint(pick->wrist).name;
    r.finger_chains = kNumFingers;
    const std::vector<std::string> conflicts = Contradictions(sk, *pick, ps.partial);
    if (!conflicts.empty()) {
      r.outcome = HandSearchOutcome::kRefused;
      r.reason = absl::StrCat(sname, " hand at ", r.wrist,
                              ": names and geometry disagree: ", JoinLimited(conflicts, 3),
                              "; give an explicit hand map");
      return r;
    }
    r.outcome = HandSearchOutcome::kFound;
    r.map = MapOf(sk, *pick, side);
    const std::string found = absl::StrCat(pick->evidence, "; ", side_note);
    r.map.detection = ps.partial.empty() ? found : absl::StrCat(notes[0], "; structural: ", found);
    r.reason = r.map.detection;
    auto resolved = ResolveHandMap(r.map, sk);
    if (!resolved.ok()) {  // not expected: the rule builds parent-linked chains
      r.outcome = HandSearchOutcome::kRefused;
      r.reason = std::string(resolved.status().message());
    }
    return r;
  }
  if (!other.empty()) {
    std::vector<std::string> names;
    for (const FoundHand* h : other) {
      names.push_back(absl::StrCat(sk.joint(h->wrist).name, " (", h->side_evidence, ")"));
    }
    notes.push_back("structural: the hands found are " + absl::StrJoin(names, ", "));
  }
  if (!st.summary.empty()) notes.push_back("structural: " + st.summary);

  // A wrist without five finger chains: named by a preset or by its tokens.
  std::vector<std::pair<int, std::string>> wrists;  // (joint, rule)
  for (const auto& [name, preset] : ps.wrists) wrists.emplace_back(sk.Find(name), preset);
  if (wrists.empty()) {
    for (int j = 0; j < sk.num_joints(); ++j) {
      if (IsWristName(sk.joint(j).name, side)) wrists.emplace_back(j, "name");
    }
  }
  auto descendants = [&](int j) {
    int n = 0;
    for (int k = j + 1; k < sk.num_joints(); ++k) n += sk.IsAncestor(j, k) ? 1 : 0;
    return n;
  };
  int best = -1, best_count = -1;
  std::string best_rule;
  for (const auto& [j, rule] : wrists) {
    const int n = descendants(j);
    if (n > best_count) best = j, best_count = n, best_rule = rule;
  }
  if (best >= 0) {
    const RunsBelow runs = AnalyzeRuns(sk, best);
    r.wrist = sk.joint(best).name;
    r.rule = best_rule;
    r.finger_chains = static_cast<int>(runs.chains.size());
    std::vector<std::string> seen;
    for (const Run& run : runs.chains) seen.push_back(RunText(sk, run));
    for (const Run& run : runs.stubs) seen.push_back(RunText(sk, run) + " (a single joint)");
    const std::string below =
        seen.empty() ? "nothing below it" : absl::StrCat("below it: ", JoinLimited(seen));
    const std::string named_by =
        best_rule == "name" ? "by its name" : absl::StrCat("named as a ", best_rule, " wrist");
    if (r.finger_chains < kNumFingers) {
      r.outcome = HandSearchOutcome::kWristOnly;
      r.reason = absl::StrCat("wrist only: ", r.wrist, " (", named_by, ") has ", r.finger_chains,
                              " finger chain", r.finger_chains == 1 ? "" : "s",
                              " of two or more joints, a hand needs five (", below, "); ",
                              absl::StrJoin(notes, "; "));
      return r;
    }
    r.outcome = HandSearchOutcome::kRefused;
    r.reason = absl::StrCat("incomplete ", sname, " hand at ", r.wrist, " (", named_by, ", ",
                            r.finger_chains, " chains: ", below, "): ", absl::StrJoin(notes, "; "),
                            "; give an explicit hand map");
    return r;
  }
  r.outcome = HandSearchOutcome::kNotFound;
  r.reason = absl::StrJoin(notes, "; ");
  return r;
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
  r.mirrored = map.mirrored.value_or(false);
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

const char* HandSearchOutcomeName(HandSearchOutcome o) {
  switch (o) {
    case HandSearchOutcome::kFound:
      return "found";
    case HandSearchOutcome::kWristOnly:
      return "wrist_only";
    case HandSearchOutcome::kNotFound:
      return "not_found";
    case HandSearchOutcome::kRefused:
      return "refused";
  }
  return "?";
}

absl::Status HandSearch::ToStatus() const {
  switch (outcome) {
    case HandSearchOutcome::kFound:
      return absl::OkStatus();
    case HandSearchOutcome::kWristOnly:
      return absl::NotFoundError(absl::StrCat(SideName(side), " hand: ", reason));
    case HandSearchOutcome::kNotFound:
      return absl::NotFoundError(absl::StrCat("no ", SideName(side), " hand found (", reason,
                                              "); give an explicit hand map"));
    case HandSearchOutcome::kRefused:
      return absl::InvalidArgumentError(reason);
  }
  return absl::InternalError("unknown hand search outcome");
}

HandSearch FindHand(const Skeleton& sk, Side side, bool side_in_names) {
  return Search(sk, side, side_in_names ? SideMode::kPreferNames : SideMode::kOneHandFile,
                SearchStructure(sk));
}

std::array<HandSearch, 2> FindHands(const Skeleton& sk, std::optional<Side> single_hand_side) {
  const StructuralResult st = SearchStructure(sk);
  std::array<HandSearch, 2> out;
  for (Side side : {Side::kLeft, Side::kRight}) {
    HandSearch& r = out[side == Side::kLeft ? 0 : 1];
    if (single_hand_side && *single_hand_side != side) {
      r.side = side;
      r.reason = absl::StrCat("not searched: a one-hand file holding the ",
                              SideName(*single_hand_side), " hand");
      continue;
    }
    r = Search(sk, side, single_hand_side ? SideMode::kOneHandFile : SideMode::kSkeletonOnly, st);
  }
  return out;
}

absl::StatusOr<std::vector<HandMap>> DetectHandMaps(const Skeleton& sk,
                                                    std::optional<Side> single_hand_side) {
  std::vector<HandMap> maps;
  if (single_hand_side) {
    // A one-hand file: ManipNet names, side-named presets for that side, or its one hand.
    HandSearch s = FindHand(sk, *single_hand_side, /*side_in_names=*/false);
    FS_RETURN_IF_ERROR(s.ToStatus());
    maps.push_back(s.map);
    return maps;
  }
  if (sk.Find("WRIST") >= 0) {
    return absl::InvalidArgumentError(
        "the skeleton has a ManipNet-style WRIST joint, whose name carries no side: give the "
        "hand's side");
  }
  const std::array<HandSearch, 2> both = FindHands(sk);
  std::vector<std::string> reasons;
  for (const HandSearch& s : both) {
    if (s.outcome == HandSearchOutcome::kFound) {
      maps.push_back(s.map);
    } else if (s.outcome == HandSearchOutcome::kRefused) {
      return s.ToStatus();
    } else {
      reasons.push_back(absl::StrCat(SideName(s.side), ": ", s.reason));
    }
  }
  if (maps.size() == 2 && maps[0].wrist == maps[1].wrist) {
    return absl::InvalidArgumentError(absl::StrCat("the left and right hands are one joint (",
                                                   maps[0].wrist, "); give explicit hand maps"));
  }
  if (maps.empty()) {
    return absl::NotFoundError(absl::StrCat("no hand found (", absl::StrJoin(reasons, "; "),
                                            "); give an explicit hand map"));
  }
  return maps;
}

absl::StatusOr<HandMap> DetectHandMap(const Skeleton& sk, Side side, bool side_in_names) {
  HandSearch s = FindHand(sk, side, side_in_names);
  FS_RETURN_IF_ERROR(s.ToStatus());
  return s.map;
}

StructuralSearch FindHandsByStructure(const Skeleton& sk) {
  const StructuralResult st = SearchStructure(sk);
  StructuralSearch out;
  out.summary = st.summary;
  for (const FoundHand& h : st.hands) {
    StructuralHand sh;
    sh.side = h.side;
    sh.map = MapOf(sk, h, h.side.value_or(Side::kRight));
    sh.evidence = absl::StrCat(h.evidence, "; ", h.side_evidence);
    sh.map.detection = sh.evidence;
    out.hands.push_back(std::move(sh));
  }
  return out;
}

absl::StatusOr<HandMap> ParseHandMapJson(std::string_view text, const std::string& name) {
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(text, name));
  auto field_error = [&](const std::string& field, const std::string& what) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": field '", field, "': ", what));
  };
  if (!j.is_object())
    return absl::InvalidArgumentError(absl::StrCat(name, ": a hand map is a JSON object"));
  for (const auto& [key, value] : j.items()) {
    if (key != "side" && key != "wrist" && key != "fingers" && key != "tips" && key != "mirrored" &&
        key != "$schema") {
      return field_error(key, "unknown field (expected side, wrist, fingers, tips, mirrored)");
    }
  }
  HandMap m;
  m.preset = "json";
  if (!j.contains("side") || !j["side"].is_string()) return field_error("side", "required string");
  auto side = ParseSide(j["side"].get<std::string>());
  if (!side.ok()) return field_error("side", std::string(side.status().message()));
  m.side = *side;
  if (j.contains("mirrored")) {
    if (!j["mirrored"].is_boolean()) return field_error("mirrored", "must be true or false");
    m.mirrored = j["mirrored"].get<bool>();
  }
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
  if (m.mirrored) j["mirrored"] = *m.mirrored;
  return j.dump(2);
}

}  // namespace fingersynth
