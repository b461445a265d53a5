// Joint hierarchy of a motion file: names, parents, rest offsets and the channels each joint
// animates.
//
// Joints are stored in depth-first (file) order, so a parent always precedes its children. Offsets
// are in metres (scaled at load time). A joint's channels index into the per-frame channel vector
// of a Motion.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/math.h"

namespace fingersynth {

enum class ChannelType : unsigned char {
  kXposition,
  kYposition,
  kZposition,
  kXrotation,
  kYrotation,
  kZrotation
};

inline bool IsRotation(ChannelType c) { return c >= ChannelType::kXrotation; }
// Axis 0/1/2 of a position or rotation channel.
inline Axis ChannelAxis(ChannelType c) { return static_cast<int>(c) % 3; }
const char* ChannelName(ChannelType c);  // "Xposition", ...

struct Joint {
  std::string name;
  int parent = -1;                    // index into Skeleton::joints, -1 for a root
  Vec3 offset = Vec3::Zero();         // rest translation from the parent, metres
  std::vector<ChannelType> channels;  // in file order
  int first_channel = 0;              // index of channels[0] in a frame's channel vector
  // "End Site" child: present for leaves in BVH. Offset in metres (may be zero, as in ManipNet
  // files).
  std::optional<Vec3> end_site;

  // Index (into `channels`) of the position channel for an axis, or -1.
  int PositionChannel(Axis a) const;
  // Rotation axes in file order, and the channel indices (into `channels`) they come from.
  std::vector<Axis> RotationAxes() const;
  std::vector<int> RotationChannelIndices() const;
};

class Skeleton {
 public:
  Skeleton() = default;
  explicit Skeleton(std::vector<Joint> joints);

  const std::vector<Joint>& joints() const { return joints_; }
  const Joint& joint(int i) const { return joints_[i]; }
  int num_joints() const { return static_cast<int>(joints_.size()); }
  int num_channels() const { return num_channels_; }

  // Index of the joint with this exact name, or -1.
  int Find(std::string_view name) const;
  // Direct children of joint i, in file order.
  const std::vector<int>& children(int i) const { return children_[i]; }
  // True if `ancestor` is `j` or one of its ancestors.
  bool IsAncestor(int ancestor, int j) const;

  // Uniform scale of all offsets (e.g. for unit conversion).
  void Scale(double s);

 private:
  std::vector<Joint> joints_;
  std::vector<std::vector<int>> children_;
  int num_channels_ = 0;
};

}  // namespace fingersynth
