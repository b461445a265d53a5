#include "synth/options.h"

#include <cmath>

#include "index/database.h"
#include "synth/method.h"
#include "synth/option_table.h"

namespace fingersynth::synth {

absl::Status SynthesisOptions::Validate() const {
  if (segmentation) FS_RETURN_IF_ERROR(WithContext(segmentation->Validate(), "segmentation"));
  if (correction) FS_RETURN_IF_ERROR(WithContext(correction->Validate(), "correction"));
  if (hand_model) FS_RETURN_IF_ERROR(WithContext(hand_model->Validate(), "hand_model"));
  // Every row's range (synth/option_table.h), then the rules between options.
  FS_RETURN_IF_ERROR(ValidateOptionRanges(*this));
  FS_RETURN_IF_ERROR(WithContext(cost.Validate(), "cost"));
  FS_RETURN_IF_ERROR(WithContext(transition.Validate(), "transition"));
  FS_RETURN_IF_ERROR(WithContext(smoother.Validate(), "smoother"));
  if (keep_k > search_k) return absl::InvalidArgumentError("keep_k must be in [1, search_k]");
  if (probe_k > search_k) return absl::InvalidArgumentError("probe_k must be in [1, search_k]");
  if (average_candidates > keep_k)
    return absl::InvalidArgumentError("average_candidates must be in [1, keep_k]");
  if (final_tolerance_m >= max_penetration_m) {
    return absl::InvalidArgumentError("final_tolerance_m must be in [0, max_penetration_m)");
  }
  if (contact_target_m >= contact_reach_m) {
    return absl::InvalidArgumentError("contact_target_m must be in [0, contact_reach_m)");
  }
  return absl::OkStatus();
}

}  // namespace fingersynth::synth
