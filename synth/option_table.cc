#include "synth/option_table.h"

#include <cmath>
#include <limits>
#include <type_traits>
#include <vector>

#include "absl/strings/str_cat.h"
#include "index/database.h"
#include "synth/method.h"

namespace fingersynth::synth {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxK = Database::kMaxK;

template <class T>
constexpr OptionType TypeOf() {
  if constexpr (std::is_same_v<T, int>) return OptionType::kInt;
  if constexpr (std::is_same_v<T, double>) return OptionType::kDouble;
  if constexpr (std::is_same_v<T, bool>) return OptionType::kBool;
  if constexpr (std::is_same_v<T, std::string>) return OptionType::kString;
}

// One row: name, SynthesisOptions member, unit, [min, max] (open ends), flag, flag scale, test
// value, help.
#define FS_OPTION(name, member, unit, min, max, min_open, max_open, flag, scale, test, help)       \
  OptionSpec {                                                                                     \
    name, TypeOf<std::remove_cvref_t<decltype(std::declval<SynthesisOptions&>().member)>>(), unit, \
        min, max, min_open, max_open, flag, scale, help, test,                                     \
        +[](SynthesisOptions& o) -> void* { return &o.member; }                                    \
  }

const std::vector<const char*>& MethodChoices();
const std::vector<const char*>& EvidenceChoices() {
  static const std::vector<const char*> names = {"votes", "sensors", "proximity",
                                                 "sensors+proximity", "votes+proximity"};
  return names;
}
const std::vector<const char*>& RetargetChoices() {
  static const std::vector<const char*> names = {"on", "off"};
  return names;
}
const std::vector<const char*>& SolverChoices() {
  static const std::vector<const char*> names = {"push_out", "least_change"};
  return names;
}

// A string row whose values are `choices` (a function returning the list).
#define FS_CHOICE_OPTION(name, member, choices, flag, test, help)           \
  OptionSpec {                                                              \
    name, OptionType::kString, "", 0, 0, false, false, flag, 1, help, test, \
        +[](SynthesisOptions& o) -> void* { return &o.member; }, &choices   \
  }

// clang-format off
const OptionSpec kOptions[] = {
  FS_OPTION("method", method, "", 0, 0, false, false, "--method", 1, 3,
            "Method: a choice per stage (synth/method.h)"),
  // Step 3: candidates.
  FS_OPTION("search_k", search_k, "", 1, kMaxK, false, false, "--search-k", 1, 48,
            "kNN candidates per input segment"),
  FS_OPTION("keep_k", keep_k, "", 1, kMaxK, false, false, "--keep-k", 1, 8,
            "Candidates kept after exact re-ranking (≤ search_k; the motion-graph layer)"),
  FS_OPTION("w_position", cost.position, "1/m", 0, kInf, false, false, "--w-position", 1, 2.0,
            "Segment cost: wrist position weight w_p"),
  FS_OPTION("w_rotation", cost.rotation, "", 0, kInf, false, false, "--w-rotation", 1, 0.3,
            "Segment cost: wrist rotation weight w_r (per unit Frobenius norm)"),
  FS_OPTION("w_correction", cost.correction, "", 0, kInf, false, false, "--w-correction", 1, 0.1,
            "Segment cost: correction weight w_c (per unit of the variant's correction)"),
  FS_OPTION("w_geometry", cost.geometry, "1/m", 0, kInf, false, false, "--w-geometry", 1, 2.0,
            "Segment cost: contact-sensor (surface around the hand) difference weight w_g; 0 = off"),
  FS_OPTION("geometry_samples", geometry_samples, "", 1, 1000, false, false, "--geometry-samples", 1, 3,
            "Frames per interaction segment at which the geometry term compares the sensors"),
  FS_OPTION("penetration_weight", penetration_weight, "1/m", 0, kInf, false, false, "--w-penetration", 1, 50,
            "Segment cost: mean deepest penetration of the candidate at the input's geometry"),
  FS_OPTION("penetration_probes", penetration_probes, "", 1, 1000, false, false, "--penetration-probes", 1, 5,
            "Frames probed per candidate by the geometry check"),
  FS_OPTION("probe_k", probe_k, "", 1, kMaxK, false, false, "--probe-k", 1, 16,
            "Candidates given the geometry check (the cheapest; ≤ search_k)"),
  FS_OPTION("query_correction_stride", query_correction_stride, "", 1, 1000, false, false,
            "--query-correction-stride", 1, 2,
            "A class without variants: its correction term measured every this many frames"),
  FS_OPTION("query_correction_exact", query_correction_exact, "", 0, 1, false, false,
            "--query-correction-exact", 1, 1,
            "A class without variants: its correction term from exact queries, not the distance grids"),
  FS_OPTION("query_correction_passes", query_correction_passes, "", 1, 100, false, false,
            "--query-correction-passes", 1, 3,
            "A class without variants: push-out passes per finger of its correction estimate"),
  FS_OPTION("query_correction_opening", query_correction_opening, "", 0, 1, false, false,
            "--query-correction-opening", 1, 1,
            "A class without variants: its correction estimate also runs the opening fallback"),
  FS_OPTION("screening_capsule_samples", screening_capsule_samples, "", 2, 1000, false, false,
            "--screening-capsule-samples", 1, 4,
            "Axis samples per capsule of the screening queries (probes, unseen-class estimate)"),
  FS_OPTION("screening_refine_steps", screening_refine_steps, "", 0, 200, false, false,
            "--screening-refine-steps", 1, 2,
            "Refinement steps per capsule of the screening queries (probes, unseen-class estimate)"),
  // Steps 4–5: transitions and the motion graph.
  FS_OPTION("w_transition_pose", transition.pose, "", 0, kInf, false, false, "--w-transition-pose", 1, 0.2,
            "Transition cost: finger pose weight (per unit mean Frobenius norm)"),
  FS_OPTION("w_transition_velocity", transition.velocity, "s/rad", 0, kInf, false, false,
            "--w-transition-velocity", 1, 0.02, "Transition cost: finger angular velocity weight"),
  FS_OPTION("transition_consecutive_factor", transition.consecutive_factor, "", 0, 1, false, false,
            "--transition-consecutive-factor", 1, 0.5,
            "Transition cost factor for candidates consecutive in the database"),
  // Step 6: combination.
  FS_OPTION("average_candidates", average_candidates, "", 1, kMaxK, false, false, "--average", 1, 3,
            "Candidates averaged per segment (≤ keep_k; 1 = the chosen one alone)"),
  FS_OPTION("average_by_path", average_by_path, "", 0, 1, false, false, "--average-by-path", 1, 1,
            "Average the candidates with the cheapest paths through them (graph min-marginals)"),
  FS_OPTION("blend_s", blend_s, "s", 0, 10, false, false, "--blend-s", 1, 0.2,
            "Blend length at each join"),
  FS_OPTION("lean_to_mean", lean_to_mean, "", 0, 1, false, false, "--lean-to-mean", 1, 0.3,
            "Lean the combined motion toward the mean pose by this much (motion kept)"),
  FS_OPTION("lean_window_s", lean_window_s, "s", 0, 10, false, false, "--lean-window-s", 1, 0.25,
            "Window of the mean that --lean-to-mean moves (0: the whole pose)"),
  FS_OPTION("confidence_lean", confidence_lean, "", 0, 1, false, false, "--confidence-lean", 1, 0.4,
            "Extra lean toward the mean pose for segments far from the database (0 = off)"),
  FS_OPTION("confidence_quantile", confidence_quantile, "", 0, 1, false, true,
            "--confidence-quantile", 1, 0.7,
            "… beyond this quantile of the database's own nearest-neighbour distances"),
  // The nearest_frame baseline (steps 3–6 frame by frame).
  FS_OPTION("nearest_frame_k", nearest_frame_k, "", 1, 4096, false, false, "--nearest-frame-k", 1, 8,
            "nearest_frame baseline: database frames averaged per input frame"),
  FS_OPTION("nearest_frame_blend", nearest_frame_blend, "", 0, 1, false, false,
            "--nearest-frame-blend", 1, 0.25,
            "nearest_frame baseline: slerp of their average toward the mean pose (0 … 1)"),
  FS_OPTION("nearest_frame_step_s", nearest_frame_step_s, "s", 0, 1, false, false,
            "--nearest-frame-step-s", 1, 0.05,
            "nearest_frame: frames searched this far apart, slerped between"),
  FS_OPTION("nearest_frame_any_class", nearest_frame_any_class, "", 0, 1, false, false,
            "--nearest-frame-any-class", 1, 1,
            "nearest_frame: search every interaction frame, not those of the segment's class"),
  FS_OPTION("frame_ensemble", frame_ensemble, "", 0, 1, false, false, "--frame-ensemble", 1, 0.3,
            "Slerp segment retrieval's combined motion toward the nearest_frame frames (0 = off)"),
  FS_OPTION("confidence_frames", confidence_frames, "", 0, 1, false, false, "--confidence-frames", 1,
            0.6, "… and up to this much more for segments far from the database (0 = off)"),
  FS_OPTION("frame_ensemble_free", frame_ensemble_free, "", 0, 1, false, false,
            "--frame-ensemble-free", 1, 1, "… free segments too (else interaction segments only)"),
  // Contact transfer (between steps 6 and 7).
  FS_CHOICE_OPTION("contact_evidence", contact_evidence, EvidenceChoices, "--contact-evidence", 0,
            "Contact transfer: what puts a finger in contact"),
  FS_OPTION("contact_sensor_k", contact_sensor_k, "", 1, 4096, false, false, "--contact-sensor-k", 1, 8,
            "Contact transfer (sensors): database frames nearest in contact sensors that vote"),
  FS_OPTION("contact_proximity_m", contact_proximity_m, "m", 0, 0.5, false, false, "--contact-proximity-mm", 1e-3, 0.015,
            "Contact transfer (proximity): combined fingertips this near the surface close"),
  FS_OPTION("contact_distance_m", contact_distance_m, "m", 0, 0.1, false, false, "--contact-distance-mm", 1e-3, 0.004,
            "Contact transfer: a database fingertip touched when its clearance was within this"),
  FS_OPTION("contact_vote", contact_vote, "", 0, 1, true, false, "--contact-vote", 1, 0.6,
            "Contact transfer: fraction of the combined candidates that must have touched"),
  FS_OPTION("contact_ramp_s", contact_ramp_s, "s", 0, 10, false, false, "--contact-ramp-s", 1, 0.2,
            "Contact transfer: ramp in and out of each contact phase"),
  FS_OPTION("contact_smoothing_s", contact_smoothing_s, "s", 0, 10, false, false, "--contact-smoothing-s", 1, 0.2,
            "Contact transfer: the closings are smoothed over this long (never deeper)"),
  FS_OPTION("contact_reach_m", contact_reach_m, "m", 0, 0.5, true, false, "--contact-reach-mm", 1e-3, 0.03,
            "Contact transfer: fingertips farther than this from the surface are left alone"),
  FS_OPTION("contact_target_m", contact_target_m, "m", 0, 0.5, false, true, "--contact-target-mm", 1e-3, 0.002,
            "Contact transfer: clearance the closed fingertip ends at (< contact reach)"),
  FS_OPTION("contact_max_curl_rad", contact_max_curl_rad, "rad", 0, kPi, true, false, "--contact-max-curl-deg",
            kDegToRad, 0.5, "Contact transfer: largest flexion change per joint"),
  // Step 7: final correction and smoother.
  FS_OPTION("smooth", smooth, "", 0, 1, false, false, "--no-smooth", 1, 0,
            "Skip the RTS smoother"),
  FS_OPTION("smoother_measurement_noise_deg", smoother.measurement_noise_deg, "deg", 0, 180, true, false,
            "--smoother-measurement-noise-deg", 1, 3.0, "RTS smoother: σ of the measured joint angle"),
  FS_OPTION("smoother_process_noise_deg_s2", smoother.process_noise_deg_s2, "deg/s²", 0, 1e9, true, false,
            "--smoother-process-noise-deg-s2", 1, 500, "RTS smoother: acceleration noise density"),
  FS_OPTION("max_penetration_m", max_penetration_m, "m", 0, 1, true, true, "--max-penetration-mm", 1e-3, 0.0015,
            "Final correction: accepted deepest penetration per frame"),
  FS_OPTION("final_tolerance_m", final_tolerance_m, "m", 0, 1, false, true, "--final-tolerance-mm", 1e-3, 0.0003,
            "Final correction pushes capsules out to this depth (< max_penetration_m)"),
  FS_OPTION("final_refine_steps", final_refine_steps, "", 0, 200, false, false, "--final-refine-steps", 1, 3,
            "Capsule-query refinement steps of the final correction"),
  FS_OPTION("shrink_steps", shrink_steps, "", 0, 64, false, false, "--shrink-steps", 1, 4,
            "Final correction: bisection steps toward the mean pose (0 = push-out only)"),
  FS_CHOICE_OPTION("final_solver", final_solver, SolverChoices, "--final-solver", 0,
            "Final correction: how a penetrating finger is moved out"),
  FS_OPTION("max_rounds", max_rounds, "", 0, 100, false, false, "--max-rounds", 1, 2,
            "Smoother + correction rounds after the first correction"),
  FS_OPTION("correction_spread_s", correction_spread_s, "s", 0, 10, false, false, "--correction-spread-s", 1, 0.04,
            "Ramp each final correction in and out over this long"),
  // Input checks and preparation.
  FS_OPTION("rig_tolerance", rig_tolerance, "", 0, 10, false, false, "--rig-tolerance", 1, 0.2,
            "Refuse finger bones differing from the database's by more than this fraction"),
  FS_OPTION("rig_tolerance_min_m", rig_tolerance_min_m, "m", 0, 1, false, false, "--rig-tolerance-min-mm", 1e-3,
            0.003, "… and by more than this length"),
  FS_OPTION("rig_scale_limit", rig_scale_limit, "", 1, 10, false, false, "--rig-scale-limit", 1, 1.25,
            "Largest overall scale (and smallest 1/scale) of the take's hand against the database's"),
  FS_CHOICE_OPTION("retarget", retarget, RetargetChoices, "--retarget", 1,
                   "A hand of another rig: retarget it (on) or refuse it (off)"),
  FS_OPTION("retarget_tip_weight", retarget_tip_weight, "", 0, 1, false, false, "--retarget-tip-weight", 1, 0.5,
            "Retargeting: how far each fingertip moves toward the database rig's (0 = directions only)"),
  FS_OPTION("retarget_ik_restarts", retarget_ik_restarts, "", 0, 10, false, false, "--retarget-ik-restarts", 1, 2,
            "Retargeting: IK restarts of the fingertip pass after a stall"),
  FS_OPTION("collider_grid_cell_m", collider_grid_cell_m, "m", 0, 1, false, false, "--grid-cell-mm", 1e-3, 0.003,
            "Signed-distance grid cell of the take's collider meshes (0 = exact queries only)"),
};
// clang-format on
#undef FS_OPTION
#undef FS_CHOICE_OPTION

const std::vector<const char*>& MethodChoices() {
  static const std::vector<const char*> names = [] {
    std::vector<const char*> v;
    for (const MethodSpec& m : Methods()) v.push_back(m.name);
    return v;
  }();
  return names;
}

// "[min, max]" with open ends as parentheses, values divided by `scale`.
std::string RangeText(const OptionSpec& s, double scale = 1) {
  auto num = [&](double v) { return std::isinf(v) ? std::string("∞") : absl::StrCat(v / scale); };
  return absl::StrCat(s.min_open ? "(" : "[", num(s.min), ", ", num(s.max),
                      s.max_open || std::isinf(s.max) ? ")" : "]");
}

}  // namespace

std::span<const OptionSpec> OptionTable() { return kOptions; }

const OptionSpec* FindOption(const std::string& name) {
  for (const OptionSpec& s : kOptions) {
    if (name == s.name) return &s;
  }
  return nullptr;
}

std::span<const char* const> OptionSpec::choices() const {
  if (type != OptionType::kString) return {};
  return choice_list ? choice_list() : MethodChoices();
}

void OptionSpec::SetTestValue(SynthesisOptions* o) const {
  switch (type) {
    case OptionType::kInt:
      *Int(*o) = static_cast<int>(test_value);
      break;
    case OptionType::kDouble:
      *Double(*o) = test_value;
      break;
    case OptionType::kBool:
      *Bool(*o) = test_value != 0;
      break;
    case OptionType::kString:
      *String(*o) = choices()[static_cast<size_t>(test_value)];
      break;
  }
}

double OptionSpec::Number(const SynthesisOptions& o) const {
  SynthesisOptions& m = const_cast<SynthesisOptions&>(o);  // field() only takes the address
  switch (type) {
    case OptionType::kInt:
      return *Int(m);
    case OptionType::kDouble:
      return *Double(m);
    case OptionType::kBool:
      return *Bool(m) ? 1 : 0;
    case OptionType::kString:
      break;
  }
  return 0;
}

nlohmann::json OptionSpec::Json(const SynthesisOptions& o) const {
  SynthesisOptions& m = const_cast<SynthesisOptions&>(o);
  switch (type) {
    case OptionType::kInt:
      return *Int(m);
    case OptionType::kDouble:
      return *Double(m);
    case OptionType::kBool:
      return *Bool(m);
    case OptionType::kString:
      return *String(m);
  }
  return nullptr;
}

absl::Status OptionSpec::SetJson(const nlohmann::json& v, SynthesisOptions* o) const {
  const auto wrong = [&](const char* want) {
    return absl::InvalidArgumentError(absl::StrCat(name, ": expected ", want, ", got ", v.dump()));
  };
  switch (type) {
    case OptionType::kInt:
      if (!v.is_number_integer()) return wrong("an integer");
      *Int(*o) = v.get<int>();
      break;
    case OptionType::kDouble:
      if (!v.is_number()) return wrong("a number");
      *Double(*o) = v.get<double>();
      break;
    case OptionType::kBool:
      if (!v.is_boolean()) return wrong("true or false");
      *Bool(*o) = v.get<bool>();
      break;
    case OptionType::kString:
      if (!v.is_string()) return wrong("a string");
      *String(*o) = v.get<std::string>();
      break;
  }
  return absl::OkStatus();
}

std::string OptionSpec::FlagHelp() const {
  std::string h = help;
  if (type == OptionType::kInt || type == OptionType::kDouble) {
    // The flag's unit: the engine's, or millimetres for a metre option given in mm.
    const std::string flag_unit = flag_scale == 1 ? unit
                                  : (std::string(unit) == "m" && flag_scale == 1e-3)
                                      ? "mm"
                                      : absl::StrCat(unit, " × ", flag_scale);
    absl::StrAppend(&h, " (", RangeText(*this, flag_scale), flag_unit.empty() ? "" : " ", flag_unit,
                    ")");
  } else if (type == OptionType::kString) {
    std::string names;
    for (const char* c : choices()) absl::StrAppend(&names, names.empty() ? "" : ", ", c);
    absl::StrAppend(&h, ": ", names);
  }
  return h;
}

absl::Status ValidateOptionRanges(const SynthesisOptions& o) {
  for (const OptionSpec& s : kOptions) {
    if (s.type == OptionType::kString) {
      const std::string& v = *s.String(const_cast<SynthesisOptions&>(o));
      bool known = false;
      for (const char* c : s.choices()) known = known || v == c;
      if (!known) {
        std::string names;
        for (const char* c : s.choices()) absl::StrAppend(&names, names.empty() ? "" : ", ", c);
        return absl::InvalidArgumentError(
            absl::StrCat(s.name, ": unknown value \"", v, "\" (known: ", names, ")"));
      }
      continue;
    }
    if (s.type == OptionType::kBool) continue;
    const double v = s.Number(o);
    const bool ok = std::isfinite(v) && (s.min_open ? v > s.min : v >= s.min) &&
                    (s.max_open ? v < s.max : v <= s.max);
    if (!ok) {
      return absl::InvalidArgumentError(
          absl::StrCat(s.name, " must be ", s.type == OptionType::kDouble ? "finite and " : "",
                       "in ", RangeText(s), ", got ", v));
    }
  }
  return absl::OkStatus();
}

nlohmann::json OptionsJson(const SynthesisOptions& options) {
  nlohmann::json j = nlohmann::json::object();
  for (const OptionSpec& s : kOptions) j[s.name] = s.Json(options);
  return j;
}

absl::Status OptionsFromJson(const nlohmann::json& json, SynthesisOptions* options) {
  if (!json.is_object()) return absl::InvalidArgumentError("options: expected an object");
  for (const auto& [key, value] : json.items()) {
    const OptionSpec* s = FindOption(key);
    if (s == nullptr)
      return absl::InvalidArgumentError(absl::StrCat("options: unknown option \"", key, "\""));
    FS_RETURN_IF_ERROR(s->SetJson(value, options));
  }
  return absl::OkStatus();
}

}  // namespace fingersynth::synth
