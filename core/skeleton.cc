#include "core/skeleton.h"

namespace fingersynth {

const char* ChannelName(ChannelType c) {
  static constexpr const char* kNames[] = {"Xposition", "Yposition", "Zposition",
                                           "Xrotation", "Yrotation", "Zrotation"};
  return kNames[static_cast<int>(c)];
}

int Joint::PositionChannel(Axis a) const {
  for (size_t i = 0; i < channels.size(); ++i) {
    if (!IsRotation(channels[i]) && ChannelAxis(channels[i]) == a) return static_cast<int>(i);
  }
  return -1;
}

std::vector<Axis> Joint::RotationAxes() const {
  std::vector<Axis> axes;
  for (ChannelType c : channels) {
    if (IsRotation(c)) axes.push_back(ChannelAxis(c));
  }
  return axes;
}

std::vector<int> Joint::RotationChannelIndices() const {
  std::vector<int> idx;
  for (size_t i = 0; i < channels.size(); ++i) {
    if (IsRotation(channels[i])) idx.push_back(static_cast<int>(i));
  }
  return idx;
}

Skeleton::Skeleton(std::vector<Joint> joints) : joints_(std::move(joints)) {
  children_.assign(joints_.size(), {});
  num_channels_ = 0;
  for (size_t i = 0; i < joints_.size(); ++i) {
    joints_[i].first_channel = num_channels_;
    num_channels_ += static_cast<int>(joints_[i].channels.size());
    if (joints_[i].parent >= 0) children_[joints_[i].parent].push_back(static_cast<int>(i));
  }
}

int Skeleton::Find(std::string_view name) const {
  for (size_t i = 0; i < joints_.size(); ++i) {
    if (joints_[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

bool Skeleton::IsAncestor(int ancestor, int j) const {
  for (int k = j; k >= 0; k = joints_[k].parent) {
    if (k == ancestor) return true;
  }
  return false;
}

void Skeleton::Scale(double s) {
  for (Joint& j : joints_) {
    j.offset *= s;
    if (j.end_site) *j.end_site *= s;
  }
}

}  // namespace fingersynth
