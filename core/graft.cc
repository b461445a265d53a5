#include "core/graft.h"

#include <algorithm>
#include <cctype>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace fingersynth {
namespace {

const char* kFingerNames[kNumFingers] = {"Thumb", "Index", "Middle", "Ring", "Pinky"};

// The rest-pose (zero rotations) world positions of every joint.
std::vector<Vec3> RestPositions(const Skeleton& sk) {
  std::vector<Vec3> p(sk.num_joints(), Vec3::Zero());
  for (int j = 0; j < sk.num_joints(); ++j) {
    const int parent = sk.joint(j).parent;
    p[j] = (parent >= 0 ? p[parent] : Vec3::Zero()) + sk.joint(j).offset;
  }
  return p;
}

// The body's up in the rest pose: the world axis (±x, ±y, ±z) nearest the direction from the root
// to a joint named like a head or a neck; +y (BVH's usual up) without one.
Vec3 UpAxis(const Skeleton& sk) {
  const std::vector<Vec3> p = RestPositions(sk);
  for (const char* key : {"head", "neck"}) {
    for (int j = 0; j < sk.num_joints(); ++j) {
      std::string name = sk.joint(j).name;
      for (char& ch : name) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
      if (name.find(key) == std::string::npos) continue;
      const Vec3 d = p[j] - p[0];
      if (!(d.norm() > 1e-9)) continue;
      Eigen::Index axis = 0;
      d.cwiseAbs().maxCoeff(&axis);
      return Vec3::Unit(axis) * (d[axis] > 0 ? 1.0 : -1.0);
    }
  }
  return Vec3::UnitY();
}

// An orthonormal frame (columns: long axis, palm normal, their cross product).
absl::StatusOr<Eigen::Matrix3d> Frame(Vec3 along, Vec3 normal, const std::string& what) {
  if (!(along.norm() > 1e-9)) return absl::InvalidArgumentError(what + ": no long axis");
  along.normalize();
  normal -= normal.dot(along) * along;
  if (!(normal.norm() > 1e-6)) {
    return absl::InvalidArgumentError(what + ": the palm normal is parallel to the long axis");
  }
  normal.normalize();
  Eigen::Matrix3d m;
  m.col(0) = along;
  m.col(1) = normal;
  m.col(2) = along.cross(normal);
  return m;
}

// A chain's knuckle: its third joint from the end, its first for chains of three joints or fewer.
int Knuckle(int chain_length) { return std::max(0, chain_length - 3); }

// The rest position of a rig chain's knuckle in the rig's wrist frame (`first`: each chain's first
// joint in the rig's flat order).
Vec3 RigKnuckle(const HandRig& rig, const std::array<int, kNumFingers>& first, int f) {
  Vec3 x = Vec3::Zero();
  for (int k = 0; k <= Knuckle(rig.chain_lengths[f]); ++k) x += rig.rest_offsets[first[f] + k];
  return x;
}

std::array<int, kNumFingers> FirstJoints(const HandRig& rig) {
  std::array<int, kNumFingers> first{};
  for (int f = 1; f < kNumFingers; ++f) first[f] = first[f - 1] + rig.chain_lengths[f - 1];
  return first;
}

// The palm normal of a hand from its long axis a and c (pinky knuckle → index knuckle).
Vec3 PalmNormal(Side side, const Vec3& a, const Vec3& c) {
  return side == Side::kRight ? c.cross(a) : a.cross(c);
}

}  // namespace

HandRig RigOf(const Skeleton& sk, const ResolvedHand& hand) {
  const std::vector<Vec3> p = RestPositions(sk);
  HandRig rig;
  rig.side = hand.side;
  rig.mirrored = hand.mirrored;
  for (int f = 0; f < kNumFingers; ++f) {
    const std::vector<int>& chain = hand.fingers[f];
    rig.chain_lengths[f] = static_cast<int>(chain.size());
    for (size_t i = 0; i < chain.size(); ++i) {
      rig.rest_offsets.push_back(i == 0 ? p[chain[0]] - p[hand.wrist] : sk.joint(chain[i]).offset);
    }
  }
  return rig;
}

double CurlAlongPalm(const HandRig& rig, int frames,
                     const std::function<Quat(int frame, int joint)>& rotation) {
  const std::array<int, kNumFingers> first = FirstJoints(rig);
  auto rest_knuckle = [&](int f) { return RigKnuckle(rig, first, f); };
  const Vec3 a = rest_knuckle(2);
  const Vec3 n = PalmNormal(rig.side, a, rest_knuckle(1) - rest_knuckle(4));
  double length = 0;
  for (int k = 0; k < rig.chain_lengths[2]; ++k) length += rig.rest_offsets[first[2] + k].norm();
  if (frames <= 0 || !(n.norm() > 1e-12) || !(length > 0)) return 0;
  const Vec3 normal = n.normalized();
  const int samples = std::min(frames, kCurlFrames);
  double sum = 0;
  int count = 0;
  for (int s = 0; s < samples; ++s) {
    const int t = static_cast<int>(static_cast<long>(s) * frames / samples);
    for (int f : {1, 2, 3}) {
      // Forward kinematics of the chain in the wrist's frame.
      Vec3 p = Vec3::Zero(), knuckle = Vec3::Zero();
      Quat q = Quat::Identity();
      for (int k = 0; k < rig.chain_lengths[f]; ++k) {
        p += q * rig.rest_offsets[first[f] + k];
        q = q * rotation(t, first[f] + k);
        if (k == Knuckle(rig.chain_lengths[f])) knuckle = p;
      }
      sum += (p - knuckle).dot(normal) / length;
      ++count;
    }
  }
  return count > 0 ? sum / count : 0;
}

HandRig RigOfRecords(Side side, const std::array<int, kNumFingers>& chain_lengths,
                     const std::vector<float>& rest_offsets, const std::vector<float>& rotations,
                     int frames) {
  HandRig rig;
  rig.side = side;
  rig.chain_lengths = chain_lengths;
  for (size_t j = 0; 3 * j + 2 < rest_offsets.size(); ++j)
    rig.rest_offsets.emplace_back(rest_offsets[3 * j], rest_offsets[3 * j + 1],
                                  rest_offsets[3 * j + 2]);
  // Mirrored or not, by how the captured fingers curl; no evidence: not.
  int J = 0;
  for (int n : chain_lengths) J += n;
  if (static_cast<int>(rig.rest_offsets.size()) == J && J > 0 && frames > 0 &&
      rotations.size() == static_cast<size_t>(frames) * J * 4) {
    const double curl = CurlAlongPalm(rig, frames, [&](int t, int k) {
      const float* q = &rotations[(static_cast<size_t>(t) * J + k) * 4];
      return Quat(q[0], q[1], q[2], q[3]).normalized();
    });
    rig.mirrored = curl < -kMirrorCurl;
  }
  return rig;
}

std::optional<bool> MirroredByCurl(const Motion& motion, const ResolvedHand& hand) {
  ResolvedHand plain = hand;
  plain.mirrored = false;
  const HandRig rig = RigOf(motion.skeleton(), plain);
  std::vector<int> joints;
  for (const std::vector<int>& chain : hand.fingers)
    joints.insert(joints.end(), chain.begin(), chain.end());
  const double curl = CurlAlongPalm(
      rig, motion.num_frames(), [&](int t, int k) { return motion.LocalRotation(t, joints[k]); });
  if (curl < -kMirrorCurl) return true;
  if (curl > kMirrorCurl) return false;
  return std::nullopt;
}

absl::StatusOr<HandGeometry> MeasureHand(const Skeleton& sk, const ResolvedHand& hand) {
  const std::vector<Vec3> p = RestPositions(sk);
  for (int f : {1, 2, 4}) {
    if (hand.fingers[f].empty())
      return absl::InvalidArgumentError("MeasureHand: a finger has no joints");
  }
  auto knuckle = [&](int f) {
    return p[hand.fingers[f][Knuckle(static_cast<int>(hand.fingers[f].size()))]] - p[hand.wrist];
  };
  HandGeometry g;
  g.long_axis = knuckle(2);
  g.palm_normal = PalmNormal(hand.geometric_side(), g.long_axis, knuckle(1) - knuckle(4));
  FS_ASSIGN_OR_RETURN(const Eigen::Matrix3d frame,
                      Frame(g.long_axis, g.palm_normal, "the hand's knuckles"));
  g.long_axis = frame.col(0);
  g.palm_normal = frame.col(1);
  // The path from the wrist to the middle finger's last joint.
  for (int j = hand.fingers[2].back(); j != hand.wrist && j >= 0; j = sk.joint(j).parent)
    g.length_m += sk.joint(j).offset.norm();
  return g;
}

absl::StatusOr<GraftResult> GraftHand(const Motion& motion, const std::string& wrist,
                                      const HandRig& rig, const GraftOptions& options) {
  const Skeleton& sk = motion.skeleton();
  const int w = sk.Find(wrist);
  if (w < 0) return absl::InvalidArgumentError(absl::StrCat("graft: no joint ", wrist));
  int total = 0;
  for (int n : rig.chain_lengths) {
    if (n < 1) return absl::InvalidArgumentError("graft: the rig has a finger without joints");
    total += n;
  }
  if (static_cast<int>(rig.rest_offsets.size()) != total) {
    return absl::InvalidArgumentError("graft: the rig's offsets do not match its chains");
  }
  if (options.long_axis && !options.long_axis->allFinite())
    return absl::InvalidArgumentError("graft: long_axis must be finite");
  if (options.palm_normal && !options.palm_normal->allFinite())
    return absl::InvalidArgumentError("graft: palm_normal must be finite");
  if (options.hand_length_m && !(*options.hand_length_m >= kMinGraftHandLengthM &&
                                 *options.hand_length_m <= kMaxGraftHandLengthM)) {
    return absl::InvalidArgumentError(absl::StrCat("graft: hand_length_m must be in [",
                                                   kMinGraftHandLengthM, ", ", kMaxGraftHandLengthM,
                                                   "] m (", *options.hand_length_m, ")"));
  }
  // The rig's canonical frame.
  const std::array<int, kNumFingers> first = FirstJoints(rig);
  auto knuckle = [&](int f) { return RigKnuckle(rig, first, f); };
  const Vec3 a = knuckle(2);
  const Vec3 n =
      PalmNormal(rig.mirrored ? OtherSide(rig.side) : rig.side, a, knuckle(1) - knuckle(4));
  FS_ASSIGN_OR_RETURN(const Eigen::Matrix3d rig_frame, Frame(a, n, "graft: the rig"));
  double rig_length = 0;
  for (int k = 0; k < rig.chain_lengths[2]; ++k)
    rig_length += rig.rest_offsets[first[2] + k].norm();
  // The take's.
  const Vec3 forearm = sk.joint(w).offset;
  const bool frame_given = options.long_axis && options.palm_normal && options.hand_length_m;
  if (!frame_given && (sk.joint(w).parent < 0 || !(forearm.norm() > 1e-6))) {
    return absl::InvalidArgumentError(
        absl::StrCat("graft: the wrist ", wrist,
                     " has no forearm (no parent, or a zero offset from it), so "
                     "the hand's direction and size are unknown"));
  }
  // The palm normal: given, else the body's down ⟂ the forearm (a T-pose's palms face down), else
  // for a forearm within kGraftVerticalDeg of vertical (arms hanging) the horizontal direction
  // toward the body's vertical axis through the root (hanging palms face the thighs).
  Vec3 palm;
  if (options.palm_normal) {
    palm = *options.palm_normal;
  } else {
    const Vec3 up = UpAxis(sk), along = forearm.normalized();
    const Vec3 down = -up - (-up).dot(along) * along;
    if (down.norm() > std::sin(kGraftVerticalDeg * kDegToRad)) {
      palm = down;
    } else {
      const std::vector<Vec3> p = RestPositions(sk);
      Vec3 medial = p[0] - p[w];
      medial -= medial.dot(up) * up;
      palm = medial;
    }
  }
  FS_ASSIGN_OR_RETURN(const Eigen::Matrix3d take_frame,
                      Frame(options.long_axis.value_or(forearm), palm,
                            absl::StrCat("graft: the take's wrist ", wrist)));
  const Eigen::Matrix3d rot = take_frame * rig_frame.transpose();
  const double target = options.hand_length_m.value_or(kGraftHandToForearm * forearm.norm());
  const double s = target / rig_length;

  // The new joints.
  std::vector<Joint> joints = sk.joints();
  auto unique = [&](std::string name) {
    auto taken = [&](const std::string& x) {
      for (const Joint& j : joints)
        if (j.name == x) return true;
      return false;
    };
    while (taken(name)) name = "fs_" + name;
    return name;
  };
  const std::string side = options.side.value_or(rig.side) == Side::kLeft ? "Left" : "Right";
  const std::vector<ChannelType> rot3 = {ChannelType::kZrotation, ChannelType::kXrotation,
                                         ChannelType::kYrotation};
  Joint frame;
  frame.name = unique(side + "HandFrame");
  frame.parent = w;
  frame.channels = rot3;
  const int frame_index = static_cast<int>(joints.size());
  joints.push_back(frame);
  GraftResult out;
  const Side shape = rig.mirrored ? OtherSide(rig.side) : rig.side;
  out.map.side = options.side.value_or(rig.side);
  out.map.mirrored = shape != out.map.side;
  out.map.wrist = frame.name;
  out.map.preset = "graft";
  int k = 0;
  for (int f = 0; f < kNumFingers; ++f) {
    int parent = frame_index;
    for (int i = 0; i < rig.chain_lengths[f]; ++i, ++k) {
      Joint j;
      j.name = unique(absl::StrCat(side, "Hand", kFingerNames[f], i + 1));
      j.parent = parent;
      j.offset = s * rig.rest_offsets[k];
      j.channels = rot3;
      if (i + 1 == rig.chain_lengths[f]) j.end_site = kGraftTipRatio * j.offset;
      parent = static_cast<int>(joints.size());
      out.map.fingers[f].push_back(j.name);
      joints.push_back(std::move(j));
    }
  }
  // Channels: the original columns as they were, the new ones zero.
  Skeleton grafted(std::move(joints));
  Motion::ChannelMatrix ch =
      Motion::ChannelMatrix::Zero(motion.num_frames(), grafted.num_channels());
  ch.leftCols(sk.num_channels()) = motion.channels();
  out.motion = Motion(std::move(grafted), motion.frame_time(), std::move(ch));
  out.motion.set_source_unit_scale(motion.source_unit_scale());
  const Quat q(rot);
  for (int t = 0; t < out.motion.num_frames(); ++t) out.motion.SetLocalRotation(t, frame_index, q);
  out.scale = s;
  out.note = absl::StrCat(
      "grafted under ", wrist, ": hand frame ", frame.name, ", scale ", s, " (hand length ", target,
      " m",
      options.hand_length_m
          ? ", given"
          : absl::StrCat(" = ", kGraftHandToForearm, " × the forearm's ", forearm.norm(), " m"),
      "), palm normal ", options.palm_normal ? "given" : "the body's down",
      options.long_axis ? ", long axis given" : "");
  return out;
}

}  // namespace fingersynth
