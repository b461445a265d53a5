// Step 1, segmentation of the input hand: exactly as ingest segments the capture (by default with
// the database's own SegmentationOptions), the input's fingers already replaced by the mean pose
// so that proximity is measured with a plausible, open-ish hand. SegmentationChoice::kWristSpeed
// ignores contact (JHS12): every segment is then a free one.
#pragma once

#include "absl/status/statusor.h"
#include "synth/stage_types.h"

namespace fingersynth::synth {

absl::StatusOr<InputSegments> SegmentInput(const HandContext& ctx);

}  // namespace fingersynth::synth
