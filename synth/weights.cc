#include "synth/weights.h"

#include <cmath>

namespace fingersynth::synth {

absl::Status CostWeights::Validate() const {
  for (double w : {position, rotation, correction, geometry}) {
    if (!(w >= 0) || !std::isfinite(w)) {
      return absl::InvalidArgumentError("cost weights must be finite and ≥ 0");
    }
  }
  return absl::OkStatus();
}

absl::Status TransitionWeights::Validate() const {
  for (double w : {pose, velocity}) {
    if (!(w >= 0) || !std::isfinite(w)) {
      return absl::InvalidArgumentError("transition weights must be finite and ≥ 0");
    }
  }
  if (!(consecutive_factor >= 0 && consecutive_factor <= 1)) {
    return absl::InvalidArgumentError("transition consecutive_factor must be in [0, 1]");
  }
  return absl::OkStatus();
}

}  // namespace fingersynth::synth
