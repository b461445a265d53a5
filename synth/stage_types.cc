#include "synth/stage_types.h"

#include "absl/strings/str_cat.h"

namespace fingersynth::synth {

std::string HandContext::Who() const {
  return absl::StrCat(input.source, ": ", SideName(side()), " hand");
}

void HandContext::Report(const char* stage, double within) const {
  if (control.progress) control.progress(stage, (hand + within) / num_hands);
}

absl::Status HandContext::Stop(const char* stage) const {
  return control.cancelled && control.cancelled()
             ? absl::CancelledError(absl::StrCat("synthesis cancelled during ", stage))
             : absl::OkStatus();
}

}  // namespace fingersynth::synth
