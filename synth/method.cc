#include "synth/method.h"

#include "absl/strings/str_cat.h"

namespace fingersynth::synth {
namespace {

using Seg = SegmentationChoice;
using Ret = RetrievalChoice;
using Rot = RotationChoice;
using Pth = PathChoice;
using Cmb = CombinationChoice;
using Cor = CorrectionChoice;
using Con = ContactChoice;
using Ens = EnsembleChoice;

// name, description, {segmentation, retrieval, rotations, path, combination, correction,
// contact, ensemble}, in eval
constexpr MethodSpec kMethods[] = {
    {"full",
     "the whole pipeline",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kMotionGraph, Cmb::kAverage,
      Cor::kCorrect, Con::kTransfer, Ens::kFrames},
     true},
    {"no_contact",
     "ablation: the full method without contact transfer (synth/contact_stage.h)",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kMotionGraph, Cmb::kAverage,
      Cor::kCorrect, Con::kNone, Ens::kFrames},
     true},
    {"no_ensemble",
     "ablation: the full method without the ensemble with frame retrieval (frame_ensemble)",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kMotionGraph, Cmb::kAverage,
      Cor::kCorrect, Con::kTransfer, Ens::kNone},
     true},
    {"no_correction",
     "the full method without step 7's collision correction (smoother kept)",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kMotionGraph, Cmb::kAverage,
      Cor::kMeasureOnly, Con::kTransfer, Ens::kFrames},
     true},
    {"no_graph",
     "ablation: each segment averages its cheapest candidates by segment cost (no graph)",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kCheapest, Cmb::kAverage, Cor::kCorrect,
      Con::kTransfer, Ens::kFrames},
     true},
    {"nearest",
     "nearest single segment: each segment's cheapest candidate alone, no graph, no averaging",
     {Seg::kContact, Ret::kDatabase, Rot::kVariants, Pth::kCheapest, Cmb::kChosenOnly,
      Cor::kCorrect, Con::kTransfer, Ens::kNone},
     true},
    {"jhs12",
     "Jörg, Hodgins & Safonova 2012: wrist-speed segments, captured rotations, no correction",
     {Seg::kWristSpeed, Ret::kDatabase, Rot::kCaptured, Pth::kMotionGraph, Cmb::kAverage,
      Cor::kMeasureOnly, Con::kNone, Ens::kNone},
     true},
    {"mean_pose",
     "the database's mean hand pose held still",
     {Seg::kContact, Ret::kMeanPose, Rot::kVariants, Pth::kCheapest, Cmb::kChosenOnly, Cor::kNone,
      Con::kNone, Ens::kNone},
     true},
    {"mean_pose_corrected",
     "the mean hand pose after the same final correction as the full method",
     {Seg::kContact, Ret::kMeanPose, Rot::kVariants, Pth::kCheapest, Cmb::kChosenOnly,
      Cor::kCorrect, Con::kNone, Ens::kNone},
     true},
    {"nearest_frame",
     "per frame, the nearest database frames in the collider's pose relative to the wrist, "
     "averaged "
     "and blended toward the mean pose, then the same final correction",
     {Seg::kContact, Ret::kNearestFrames, Rot::kCaptured, Pth::kCheapest, Cmb::kAverage,
      Cor::kCorrect, Con::kNone, Ens::kNone},
     true},
};

}  // namespace

std::span<const MethodSpec> Methods() { return kMethods; }

std::string MethodNames() {
  std::string s;
  for (const MethodSpec& m : kMethods) absl::StrAppend(&s, s.empty() ? "" : ", ", m.name);
  return s;
}

absl::StatusOr<const MethodSpec*> FindMethod(std::string_view name) {
  for (const MethodSpec& m : kMethods) {
    if (name == m.name) return &m;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown method \"", std::string(name), "\" (known: ", MethodNames(), ")"));
}

}  // namespace fingersynth::synth
