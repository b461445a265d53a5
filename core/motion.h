// A motion clip: a skeleton and, per frame, the value of every channel.
//
// Channel values are kept as read (rotation channels in degrees, exactly as in the file; position
// channels in metres after unit scaling), so that writing a clip back reproduces every value it was
// not asked to change. Local rotations and translations are derived on demand:
//   local rotation    = product of the joint's rotation channels in file order (column vectors);
//   local translation = the offset, with each axis that has a position channel replaced by that
//                       channel;
//   world(j)          = world(parent) * Translate(local translation) * Rotate(local rotation).
#pragma once

#include <string>
#include <vector>

#include "core/math.h"
#include "core/skeleton.h"

namespace fingersynth {

class Motion {
 public:
  using ChannelMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

  Motion() = default;
  Motion(Skeleton skeleton, double frame_time_s, ChannelMatrix channels);

  const Skeleton& skeleton() const { return skeleton_; }
  Skeleton& mutable_skeleton() { return skeleton_; }
  double frame_time() const { return frame_time_; }  // seconds
  double fps() const { return 1.0 / frame_time_; }
  int num_frames() const { return static_cast<int>(channels_.rows()); }
  const ChannelMatrix& channels() const { return channels_; }
  ChannelMatrix& mutable_channels() { return channels_; }

  // Metres per unit of the file this clip came from (1 if built in memory); used when writing
  // it back.
  double source_unit_scale() const { return source_unit_scale_; }
  void set_source_unit_scale(double s) { source_unit_scale_ = s; }

  Quat LocalRotation(int frame, int joint) const;
  Vec3 LocalTranslation(int frame, int joint) const;
  // Sets the joint's rotation channels so that LocalRotation equals q as far as the channels allow
  // (exactly for three rotation channels). The current values choose the Euler branch (continuity).
  void SetLocalRotation(int frame, int joint, const Quat& q);

  // World transforms of all joints at a frame (out is resized to num_joints).
  void GlobalTransforms(int frame, std::vector<Iso3>* out) const;
  // World transform of one joint (walks up the chain).
  Iso3 GlobalTransform(int frame, int joint) const;

  // A copy holding frames [begin, end), the range clamped to the clip's frames.
  Motion Slice(int begin, int end) const;

 private:
  Skeleton skeleton_;
  double frame_time_ = 1.0 / 120.0;
  ChannelMatrix channels_;
  double source_unit_scale_ = 1.0;
};

}  // namespace fingersynth
