#include "core/options_json.h"

namespace fingersynth {

nlohmann::json SegmentationOptionsToJson(const SegmentationOptions& s) {
  return {{"enter_m", s.hysteresis.enter_m},
          {"exit_m", s.hysteresis.exit_m},
          {"cull_distance_m", s.proximity.cull_distance_m},
          {"exact_signal", s.proximity.exact_signal},
          {"min_interaction_s", s.min_interaction_s},
          {"merge_gap_s", s.merge_gap_s},
          {"min_segment_s", s.min_segment_s},
          {"max_segment_s", s.max_segment_s},
          {"speed_smoothing_s", s.speed_smoothing_s},
          {"use_interactions", s.use_interactions}};
}

absl::Status SegmentationOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                         SegmentationOptions* s) {
  JsonFields g(j, context);
  FS_RETURN_IF_ERROR(g.Number("enter_m", &s->hysteresis.enter_m, 0, 1));
  FS_RETURN_IF_ERROR(g.Number("exit_m", &s->hysteresis.exit_m, 0, 1));
  FS_RETURN_IF_ERROR(g.Number("cull_distance_m", &s->proximity.cull_distance_m, 0, 10));
  FS_RETURN_IF_ERROR(g.Bool("exact_signal", &s->proximity.exact_signal));
  FS_RETURN_IF_ERROR(g.Number("min_interaction_s", &s->min_interaction_s, 0, 3600));
  FS_RETURN_IF_ERROR(g.Number("merge_gap_s", &s->merge_gap_s, 0, 3600));
  FS_RETURN_IF_ERROR(g.Number("min_segment_s", &s->min_segment_s, 0, 3600));
  FS_RETURN_IF_ERROR(g.Number("max_segment_s", &s->max_segment_s, 0, 3600));
  FS_RETURN_IF_ERROR(g.Number("speed_smoothing_s", &s->speed_smoothing_s, 0, 10));
  FS_RETURN_IF_ERROR(g.Bool("use_interactions", &s->use_interactions));
  return g.Finish();
}

nlohmann::json CorrectionOptionsToJson(const CorrectionOptions& c) {
  return {{"tolerance_m", c.tolerance_m},
          {"contact_margin_m", c.contact_margin_m},
          {"max_passes_per_finger", c.max_passes_per_finger},
          {"palm_fraction_of_first_bone", c.palm_fraction_of_first_bone},
          {"accept_ratio", c.accept_ratio},
          {"opening_steps", c.opening_steps},
          {"capsule_samples", c.capsule.samples},
          {"capsule_refine_steps", c.capsule.refine_steps},
          {"ik_max_iterations", c.ik.max_iterations},
          {"ik_tolerance_m", c.ik.tolerance_m},
          {"ik_max_restarts", c.ik.max_restarts}};
}

absl::Status CorrectionOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                       CorrectionOptions* c) {
  JsonFields g(j, context);
  FS_RETURN_IF_ERROR(g.Number("tolerance_m", &c->tolerance_m, 0, 1));
  FS_RETURN_IF_ERROR(g.Number("contact_margin_m", &c->contact_margin_m, 0, 1));
  FS_RETURN_IF_ERROR(g.Integer("max_passes_per_finger", &c->max_passes_per_finger, 1, 1000));
  FS_RETURN_IF_ERROR(
      g.Number("palm_fraction_of_first_bone", &c->palm_fraction_of_first_bone, 0, 0.999));
  FS_RETURN_IF_ERROR(g.Number("accept_ratio", &c->accept_ratio, 1e-6, 1));
  FS_RETURN_IF_ERROR(g.Integer("opening_steps", &c->opening_steps, 0, 64));
  FS_RETURN_IF_ERROR(g.Integer("capsule_samples", &c->capsule.samples, 2, 1000));
  FS_RETURN_IF_ERROR(g.Integer("capsule_refine_steps", &c->capsule.refine_steps, 0, 200));
  FS_RETURN_IF_ERROR(g.Integer("ik_max_iterations", &c->ik.max_iterations, 1, 10000));
  FS_RETURN_IF_ERROR(g.Number("ik_tolerance_m", &c->ik.tolerance_m, 1e-9, 1));
  FS_RETURN_IF_ERROR(g.Integer("ik_max_restarts", &c->ik.max_restarts, 0, 10));
  return g.Finish();
}

nlohmann::json HandModelOptionsToJson(const HandModelOptions& h) {
  return {{"radius_scale", h.radius_scale},
          {"tip_length_ratio", h.tip_length_ratio},
          {"tip_length_m", h.tip_length_m}};
}

absl::Status HandModelOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                      HandModelOptions* h) {
  JsonFields g(j, context);
  FS_RETURN_IF_ERROR(g.Number("radius_scale", &h->radius_scale, 1e-3, 100));
  FS_RETURN_IF_ERROR(g.Number("tip_length_ratio", &h->tip_length_ratio, 1e-3, 10));
  FS_RETURN_IF_ERROR(g.Number("tip_length_m", &h->tip_length_m, 0, 1));
  return g.Finish();
}

nlohmann::json ContactSensorOptionsToJson(const ContactSensorOptions& o) {
  return {{"curl_samples", o.curl_samples}, {"curl_max_rad", o.curl_max_rad}, {"cap_m", o.cap_m}};
}

absl::Status ContactSensorOptionsFromJson(const nlohmann::json& j, const std::string& context,
                                          ContactSensorOptions* o) {
  JsonFields g(j, context);
  FS_RETURN_IF_ERROR(g.Integer("curl_samples", &o->curl_samples, 1, 32));
  FS_RETURN_IF_ERROR(g.Number("curl_max_rad", &o->curl_max_rad, 0, kPi));
  FS_RETURN_IF_ERROR(g.Number("cap_m", &o->cap_m, 1e-4, 0.999));
  FS_RETURN_IF_ERROR(g.Finish());
  return WithContext(o->Validate(), context);
}

}  // namespace fingersynth
