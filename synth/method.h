// Synthesis methods as choices per stage (the full method, its ablations and the baselines of the
// evaluation protocol, ../shared/DESIGN.md). A method is a row of the table in method.cc: a name, a
// sentence, and one choice for each of the stages of synth/pipeline.md's composition:
//
//   step 1   segmentation   contact + wrist speed (the poster)  |  wrist speed only (JHS12)
//   step 3   retrieval      database segments  |  none: the database's mean pose held still  |
//                           database frames, per input frame (steps 3–6, synth/frame_stage.h)
//            rotations      corrected variant R* of the input's class  |  captured R (JHS12)
//   4–5      path           motion graph  |  cheapest candidate per segment
//   6        combination    average of the layer's best  |  the chosen candidate alone
//   6        ensemble       blend toward the frame retrieval (frame_ensemble)  |  none
//   6–7      contact        transfer the candidates' fingertip contacts  |  none
//   7        correction     correct + smooth loop  |  smooth, measure only  |  nothing
//
// Adding a method is one line in kMethods (method.cc) when its stages exist; a method that needs
// new logic adds one enumerator here and its branch in the one stage that implements it.
#pragma once

#include <span>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace fingersynth::synth {

enum class SegmentationChoice { kContact, kWristSpeed };
enum class RetrievalChoice { kDatabase, kMeanPose, kNearestFrames };
enum class RotationChoice { kVariants, kCaptured };
enum class PathChoice { kMotionGraph, kCheapest };
enum class CombinationChoice { kAverage, kChosenOnly };
enum class CorrectionChoice { kCorrect, kMeasureOnly, kNone };
enum class ContactChoice { kTransfer, kNone };  // synth/contact_stage.h
enum class EnsembleChoice { kFrames, kNone };   // synth/combine_stage.h EnsembleAmounts

struct StageChoices {
  SegmentationChoice segmentation = SegmentationChoice::kContact;
  RetrievalChoice retrieval = RetrievalChoice::kDatabase;
  RotationChoice rotations = RotationChoice::kVariants;
  PathChoice path = PathChoice::kMotionGraph;
  CombinationChoice combination = CombinationChoice::kAverage;
  CorrectionChoice correction = CorrectionChoice::kCorrect;
  ContactChoice contact = ContactChoice::kNone;
  EnsembleChoice ensemble = EnsembleChoice::kNone;
};

struct MethodSpec {
  const char* name;
  const char* description;
  StageChoices stages;
  bool in_evaluation;  // run by `fingersynth eval` by default
};

// Every method, in the evaluation's order ("full" first).
std::span<const MethodSpec> Methods();
// The method of that name; InvalidArgument listing the known names otherwise.
absl::StatusOr<const MethodSpec*> FindMethod(std::string_view name);
// "full, no_correction, …" (for help texts and messages).
std::string MethodNames();

}  // namespace fingersynth::synth
