#include "democap/rig.h"

#include <cmath>

namespace fingersynth::democap {
namespace {

constexpr std::array<const char*, 5> kFingers = {"Thumb", "Index", "Middle", "Ring", "Pinky"};

// Rotation taking unit vectors (a0, b0) to (a1, b1) where b is made perpendicular to a.
Quat AlignTwo(const Vec3& a0, const Vec3& b0, const Vec3& a1, const Vec3& b1) {
  auto frame = [](const Vec3& a, const Vec3& b) {
    Eigen::Matrix3d m;
    const Vec3 x = a.normalized();
    Vec3 y = b - b.dot(x) * x;
    if (y.norm() < 1e-12) y = x.unitOrthogonal();
    y.normalize();
    m.col(0) = x;
    m.col(1) = y;
    m.col(2) = x.cross(y);
    return m;
  };
  return Quat(frame(a1, b1) * frame(a0, b0).transpose()).normalized();
}

}  // namespace

DemoRig MakeDemoRig() {
  DemoRig rig;
  std::vector<Joint> joints;
  auto add = [&](const std::string& name, int parent, const Vec3& offset, bool root = false) {
    Joint j;
    j.name = "mixamorig:" + name;
    j.parent = parent;
    j.offset = offset;
    if (root)
      j.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition};
    j.channels.insert(j.channels.end(),
                      {ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation});
    joints.push_back(j);
    return static_cast<int>(joints.size()) - 1;
  };
  rig.hips = add("Hips", -1, Vec3(0, 0.95, 0), true);
  rig.spine = add("Spine", rig.hips, Vec3(0, 0.10, 0));
  rig.spine1 = add("Spine1", rig.spine, Vec3(0, 0.12, 0));
  rig.spine2 = add("Spine2", rig.spine1, Vec3(0, 0.12, 0));
  rig.neck = add("Neck", rig.spine2, Vec3(0, 0.14, 0));
  rig.head = add("Head", rig.neck, Vec3(0, 0.10, 0.01));
  joints.back().end_site = Vec3(0, 0.18, 0);
  // Finger bases relative to the wrist (left hand: +x forward along the arm, +z toward the thumb)
  // and phalanx lengths (adult hand, metres).
  const std::array<Vec3, 5> base = {Vec3(0.022, -0.012, 0.028), Vec3(0.092, 0, 0.024),
                                    Vec3(0.095, 0, 0.004), Vec3(0.089, 0, -0.015),
                                    Vec3(0.080, 0, -0.032)};
  const double bones[5][3] = {{0.036, 0.032, 0.027},
                              {0.045, 0.026, 0.020},
                              {0.050, 0.030, 0.021},
                              {0.046, 0.028, 0.020},
                              {0.036, 0.021, 0.018}};
  for (int s = 0; s < 2; ++s) {
    const std::string side = s == 0 ? "Left" : "Right";
    const double mx = s == 0 ? 1.0 : -1.0;
    ArmJoints& arm = rig.arms[s];
    arm.shoulder = add(side + "Shoulder", rig.spine2, Vec3(mx * 0.06, 0.10, 0));
    arm.arm = add(side + "Arm", arm.shoulder, Vec3(mx * 0.12, 0, 0));
    arm.forearm = add(side + "ForeArm", arm.arm, Vec3(mx * 0.28, 0, 0));
    arm.hand = add(side + "Hand", arm.forearm, Vec3(mx * 0.26, 0, 0));
    for (int f = 0; f < 5; ++f) {
      const Vec3 dir = f == 0 ? Vec3(mx * 0.72, -0.12, 0.68).normalized() : Vec3(mx, 0, 0);
      Vec3 b = base[f];
      b.x() *= mx;
      int j = add(side + "Hand" + kFingers[f] + "1", arm.hand, b);
      j = add(side + "Hand" + kFingers[f] + "2", j, dir * bones[f][0]);
      j = add(side + "Hand" + kFingers[f] + "3", j, dir * bones[f][1]);
      add(side + "Hand" + kFingers[f] + "4", j, dir * bones[f][2]);
      joints.back().end_site = dir * 0.004;
    }
  }
  for (int s = 0; s < 2; ++s) {
    const double mx = s == 0 ? 1.0 : -1.0;
    const std::string side = s == 0 ? "Left" : "Right";
    int j = add(side + "UpLeg", rig.hips, Vec3(mx * 0.09, -0.06, 0));
    j = add(side + "Leg", j, Vec3(0, -0.42, 0));
    j = add(side + "Foot", j, Vec3(0, -0.40, 0));
    add(side + "ToeBase", j, Vec3(0, -0.05, 0.12));
    joints.back().end_site = Vec3(0, 0, 0.06);
  }
  rig.skeleton = Skeleton(std::move(joints));
  for (int s = 0; s < 2; ++s) {
    auto map = DetectHandMap(rig.skeleton, s == 0 ? Side::kLeft : Side::kRight);
    rig.hand_maps[s] = *map;
    auto resolved = ResolveHandMap(*map, rig.skeleton);
    rig.hands[s] = *HandModel::Build(rig.skeleton, *resolved);
  }
  return rig;
}

Pose RestPose(const DemoRig& rig) {
  Pose p;
  p.local.assign(rig.skeleton.num_joints(), Quat::Identity());
  p.root = rig.skeleton.joint(rig.hips).offset;
  return p;
}

void PoseGlobals(const DemoRig& rig, const Pose& pose, std::vector<Iso3>* g) {
  const Skeleton& sk = rig.skeleton;
  g->resize(sk.num_joints());
  for (int i = 0; i < sk.num_joints(); ++i) {
    Iso3 local = Iso3::Identity();
    local.translate(i == rig.hips ? pose.root : sk.joint(i).offset);
    local.rotate(pose.local[i]);
    const int p = sk.joint(i).parent;
    (*g)[i] = p >= 0 ? (*g)[p] * local : local;
  }
}

double SolveArm(const DemoRig& rig, int side, const Iso3& wrist, const Vec3& pole, Pose* pose) {
  const Skeleton& sk = rig.skeleton;
  const ArmJoints& a = rig.arms[side];
  pose->local[a.shoulder] = Quat::Identity();
  std::vector<Iso3> g;
  PoseGlobals(rig, *pose, &g);
  const Vec3 s = g[a.arm].translation();
  const double l1 = sk.joint(a.forearm).offset.norm(), l2 = sk.joint(a.hand).offset.norm();
  Vec3 to = wrist.translation() - s;
  double d = to.norm();
  double miss = 0;
  const double reach = (l1 + l2) * 0.9999, inner = std::abs(l1 - l2) * 1.0001 + 1e-6;
  if (d > reach) {
    miss = d - reach;
    to *= reach / d;
    d = reach;
  } else if (d < inner) {
    miss = inner - d;
    to *= inner / std::max(d, 1e-9);
    d = inner;
  }
  const Vec3 dir = to / d;
  // Elbow: law of cosines, bent toward the pole direction projected perpendicular to the arm line.
  const double cos_a = std::clamp((l1 * l1 + d * d - l2 * l2) / (2 * l1 * d), -1.0, 1.0);
  Vec3 bend = pole - pole.dot(dir) * dir;
  if (bend.norm() < 1e-9) bend = dir.unitOrthogonal();
  bend.normalize();
  const Vec3 elbow = s + l1 * (cos_a * dir + std::sqrt(1 - cos_a * cos_a) * bend);
  const Vec3 hand_pos = s + to;
  // Rest directions (world) of the upper arm and forearm, and a rest "up" to fix the twist.
  const Vec3 rest_dir = sk.joint(a.forearm).offset.normalized();
  const Quat parent = Quat(g[a.shoulder].linear());
  const Vec3 upper = (elbow - s).normalized(), fore = (hand_pos - elbow).normalized();
  // Upper arm: rest direction → upper, rest bend (−z, elbows bend backward at rest) → bend.
  const Quat arm_world = AlignTwo(rest_dir, Vec3(0, 0, -1), upper, bend);
  pose->local[a.arm] = (parent.conjugate() * arm_world).normalized();
  // Forearm: the same bend-plane normal m, so the elbow has no spurious twist.
  const Vec3 m = upper.cross(bend).normalized();
  const Quat fore_world_twistfree = AlignTwo(rest_dir, Vec3(0, 0, -1), fore, m.cross(fore));
  // Distribute the hand's twist about the forearm axis into the forearm (as a real forearm
  // pronates).
  const Quat hand_world(wrist.linear());
  Quat fore_world = fore_world_twistfree;
  {
    const Quat rel = fore_world_twistfree.conjugate() * hand_world;  // hand in the forearm frame
    const Vec3 axis = rest_dir;  // forearm frame's bone axis equals the rest direction
    const double twist = 2 * std::atan2(rel.vec().dot(axis), rel.w());
    fore_world = fore_world_twistfree * Quat(Eigen::AngleAxisd(0.7 * WrapAngle(twist), axis));
  }
  pose->local[a.forearm] = (arm_world.conjugate() * fore_world).normalized();
  pose->local[a.hand] = (fore_world.conjugate() * hand_world).normalized();
  return miss;
}

Quat HandOrientation(int side, const Vec3& fingers, const Vec3& palm) {
  const Vec3 rest_fingers(side == 0 ? 1.0 : -1.0, 0, 0), rest_palm(0, -1, 0);
  return AlignTwo(rest_fingers, rest_palm, fingers, palm);
}

Vec3 PalmSkinPoint(int side) { return Vec3(side == 0 ? 0.055 : -0.055, -0.02, 0.0); }

void WritePose(const DemoRig& rig, const Pose& pose, int t, Motion* motion) {
  if (t > 0) motion->mutable_channels().row(t) = motion->channels().row(t - 1);
  const Joint& root = rig.skeleton.joint(rig.hips);
  for (int c = 0; c < 3; ++c) motion->mutable_channels()(t, root.first_channel + c) = pose.root[c];
  for (int j = 0; j < rig.skeleton.num_joints(); ++j) motion->SetLocalRotation(t, j, pose.local[j]);
}

}  // namespace fingersynth::democap
