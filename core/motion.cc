#include "core/motion.h"

#include <algorithm>
#include <array>

namespace fingersynth {

Motion::Motion(Skeleton skeleton, double frame_time_s, ChannelMatrix channels)
    : skeleton_(std::move(skeleton)), frame_time_(frame_time_s), channels_(std::move(channels)) {}

Quat Motion::LocalRotation(int frame, int joint) const {
  const Joint& j = skeleton_.joint(joint);
  Quat q = Quat::Identity();
  const double* row = channels_.row(frame).data() + j.first_channel;
  for (size_t c = 0; c < j.channels.size(); ++c) {
    if (!IsRotation(j.channels[c])) continue;
    q = q * Quat(Eigen::AngleAxisd(row[c] * kDegToRad, UnitAxis(ChannelAxis(j.channels[c]))));
  }
  return q;
}

Vec3 Motion::LocalTranslation(int frame, int joint) const {
  const Joint& j = skeleton_.joint(joint);
  Vec3 t = j.offset;
  const double* row = channels_.row(frame).data() + j.first_channel;
  for (size_t c = 0; c < j.channels.size(); ++c) {
    if (IsRotation(j.channels[c])) continue;
    t[ChannelAxis(j.channels[c])] = row[c];
  }
  return t;
}

void Motion::SetLocalRotation(int frame, int joint, const Quat& q) {
  const Joint& j = skeleton_.joint(joint);
  // The rotation channels (at most three are written, as RotationAxes/RotationChannelIndices
  // list them), without allocating: this runs for every finger joint of every synthesized frame.
  std::array<int, 3> idx{};
  std::array<Axis, 3> axes{};
  size_t n = 0;
  for (size_t c = 0; c < j.channels.size() && n < 3; ++c) {
    if (!IsRotation(j.channels[c])) continue;
    idx[n] = static_cast<int>(c);
    axes[n++] = ChannelAxis(j.channels[c]);
  }
  if (n == 0) return;
  double* row = channels_.row(frame).data() + j.first_channel;
  std::array<double, 3> hint{}, out{};
  for (size_t i = 0; i < n; ++i) hint[i] = row[idx[i]] * kDegToRad;
  QuatToEuler(q, std::span(axes.data(), n), std::span(hint.data(), n), std::span(out.data(), n));
  for (size_t i = 0; i < n; ++i) row[idx[i]] = out[i] * kRadToDeg;
}

void Motion::GlobalTransforms(int frame, std::vector<Iso3>* out) const {
  const int n = skeleton_.num_joints();
  out->resize(n);
  for (int i = 0; i < n; ++i) {
    Iso3 local = Iso3::Identity();
    local.translate(LocalTranslation(frame, i));
    local.rotate(LocalRotation(frame, i));
    const int p = skeleton_.joint(i).parent;
    (*out)[i] = p >= 0 ? (*out)[p] * local : local;
  }
}

Iso3 Motion::GlobalTransform(int frame, int joint) const {
  Iso3 t = Iso3::Identity();
  for (int k = joint; k >= 0; k = skeleton_.joint(k).parent) {
    Iso3 local = Iso3::Identity();
    local.translate(LocalTranslation(frame, k));
    local.rotate(LocalRotation(frame, k));
    t = local * t;
  }
  return t;
}

Motion Motion::Slice(int begin, int end) const {
  begin = std::clamp(begin, 0, num_frames());
  end = std::clamp(end, begin, num_frames());
  Motion m(skeleton_, frame_time_, channels_.middleRows(begin, end - begin));
  m.source_unit_scale_ = source_unit_scale_;
  return m;
}

}  // namespace fingersynth
