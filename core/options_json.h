// The option structs of core (segmentation, correction, hand model) as JSON and back. One reader
// and one writer each, shared by the manifest (build parameters), the database (which stores the
// parameters it was built with, so that synthesis segments and corrects its input the same way)
// and the service.
//
// Readers overlay: members present in the object replace the corresponding fields of `*options`,
// absent members keep their current values. They are strict: a member of the wrong type or out of
// range, or an unknown member, is an error naming `context` and the member.
#pragma once

#include <string>

#include "core/contact.h"
#include "core/correction.h"
#include "core/hand_model.h"
#include "core/json_util.h"
#include "core/segmentation.h"
#include "core/status.h"

namespace fingersynth {

nlohmann::json SegmentationOptionsToJson(const SegmentationOptions& options);
absl::Status SegmentationOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                         SegmentationOptions* options);

nlohmann::json CorrectionOptionsToJson(const CorrectionOptions& options);
absl::Status CorrectionOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                       CorrectionOptions* options);

// The scalar options (radius_scale, tip_length_ratio, tip_length_m); the per-finger radii and joint
// limits keep their defaults (they are not configurable from JSON yet).
nlohmann::json HandModelOptionsToJson(const HandModelOptions& options);
absl::Status HandModelOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                      HandModelOptions* options);
nlohmann::json ContactSensorOptionsToJson(const ContactSensorOptions& options);
absl::Status ContactSensorOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                          ContactSensorOptions* options);

}  // namespace fingersynth
