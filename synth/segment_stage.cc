#include "synth/segment_stage.h"

#include "core/status.h"

namespace fingersynth::synth {

absl::StatusOr<InputSegments> SegmentInput(const HandContext& ctx) {
  SegmentationOptions options = *ctx.options.segmentation;
  if (ctx.stages.segmentation == SegmentationChoice::kWristSpeed) options.use_interactions = false;
  InputSegments out;
  FS_ASSIGN_OR_RETURN(out.segments,
                      WithContext(SegmentHand(ctx.input, ctx.hand, ctx.model, options), ctx.Who()));
  return out;
}

}  // namespace fingersynth::synth
