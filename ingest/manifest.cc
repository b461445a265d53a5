#include "ingest/manifest.h"

#include <algorithm>
#include <cctype>

#include "core/file_io.h"
#include "core/json_util.h"
#include "index/database.h"

namespace fingersynth::ingest {

namespace {

bool ValidClassName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  return std::all_of(s.begin(), s.end(), [](unsigned char c) {
    return std::isalnum(c) || c == '_' || c == '-' || c == '.';
  });
}

// The spec's options (without the descriptive "layout" member of FeatureSpec::ToJson).
nlohmann::json FeatureJson(const FeatureSpec& spec) {
  nlohmann::json j = nlohmann::json::parse(spec.ToJson());
  j.erase("layout");
  return j;
}

}  // namespace

absl::Status BuildParams::Validate() const {
  if (splits.empty()) return absl::InvalidArgumentError("build.splits: empty");
  for (const std::string& s : splits) {
    if (s != "train" && s != "eval") {
      return absl::InvalidArgumentError("build.splits: unknown split \"" + s + "\"");
    }
  }
  FS_RETURN_IF_ERROR(WithContext(segmentation.Validate(), "build.segmentation"));
  FS_RETURN_IF_ERROR(WithContext(correction.Validate(), "build.correction"));
  FS_RETURN_IF_ERROR(WithContext(hand_model.Validate(), "build.hand_model"));
  FS_RETURN_IF_ERROR(WithContext(features.Validate(), "build.features"));
  FS_RETURN_IF_ERROR(WithContext(knn.Validate(), "build.index"));
  FS_RETURN_IF_ERROR(WithContext(canonical_geometry.grid.Validate(), "build.distance_grid"));
  if (variant_stride < 1 || variant_stride > 64) {
    return absl::InvalidArgumentError("build.variant_stride must be in [1, 64]");
  }
  return absl::OkStatus();
}

std::string BuildParams::ToJson() const {
  const SegmentationOptions& s = segmentation;
  const CorrectionOptions& c = correction;
  nlohmann::json j = {
      {"splits", splits},
      {"segmentation",
       {{"enter_m", s.hysteresis.enter_m},
        {"exit_m", s.hysteresis.exit_m},
        {"cull_distance_m", s.proximity.cull_distance_m},
        {"min_interaction_s", s.min_interaction_s},
        {"merge_gap_s", s.merge_gap_s},
        {"min_segment_s", s.min_segment_s},
        {"max_segment_s", s.max_segment_s},
        {"speed_smoothing_s", s.speed_smoothing_s},
        {"use_interactions", s.use_interactions}}},
      {"correction",
       {{"tolerance_m", c.tolerance_m},
        {"contact_margin_m", c.contact_margin_m},
        {"max_passes_per_finger", c.max_passes_per_finger},
        {"palm_fraction_of_first_bone", c.palm_fraction_of_first_bone},
        {"accept_ratio", c.accept_ratio},
        {"opening_steps", c.opening_steps},
        {"capsule_samples", c.capsule.samples},
        {"capsule_refine_steps", c.capsule.refine_steps},
        {"ik_max_iterations", c.ik.max_iterations},
        {"ik_tolerance_m", c.ik.tolerance_m}}},
      {"hand_model",
       {{"radius_scale", hand_model.radius_scale},
        {"tip_length_ratio", hand_model.tip_length_ratio},
        {"tip_length_m", hand_model.tip_length_m}}},
      {"features", FeatureJson(features)},
      {"index", nlohmann::json::parse(KnnParamsToJson(knn))},
      {"variant_stride", variant_stride},
      {"distance_grid",
       {{"enabled", canonical_geometry.distance_grid},
        {"cell_m", canonical_geometry.grid.cell_m},
        {"margin_m", canonical_geometry.grid.margin_m},
        {"max_points", canonical_geometry.grid.max_points}}}};
  return j.dump(2);
}

absl::StatusOr<BuildParams> ParseBuildParams(const nlohmann::json& build,
                                             const std::string& context) {
  BuildParams p;
  if (build.is_null()) return p;
  JsonFields f(build, context);
  if (build.is_object() && build.contains("splits")) {
    const nlohmann::json& s = build["splits"];
    if (!s.is_array()) return absl::InvalidArgumentError(f.Context("splits") + ": must be a list");
    p.splits.clear();
    for (const auto& x : s) {
      if (!x.is_string()) {
        return absl::InvalidArgumentError(f.Context("splits") + ": must be strings");
      }
      p.splits.push_back(x.get<std::string>());
    }
  }
  f.Mark("splits");
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("segmentation"));
    if (o != nullptr) {
      JsonFields g(*o, f.Context("segmentation"));
      SegmentationOptions& s = p.segmentation;
      FS_RETURN_IF_ERROR(g.Number("enter_m", &s.hysteresis.enter_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Number("exit_m", &s.hysteresis.exit_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Number("cull_distance_m", &s.proximity.cull_distance_m, 0, 10));
      FS_RETURN_IF_ERROR(g.Number("min_interaction_s", &s.min_interaction_s, 0, 3600));
      FS_RETURN_IF_ERROR(g.Number("merge_gap_s", &s.merge_gap_s, 0, 3600));
      FS_RETURN_IF_ERROR(g.Number("min_segment_s", &s.min_segment_s, 0, 3600));
      FS_RETURN_IF_ERROR(g.Number("max_segment_s", &s.max_segment_s, 0, 3600));
      FS_RETURN_IF_ERROR(g.Number("speed_smoothing_s", &s.speed_smoothing_s, 0, 10));
      FS_RETURN_IF_ERROR(g.Bool("use_interactions", &s.use_interactions));
      FS_RETURN_IF_ERROR(g.Finish());
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("correction"));
    if (o != nullptr) {
      JsonFields g(*o, f.Context("correction"));
      CorrectionOptions& c = p.correction;
      FS_RETURN_IF_ERROR(g.Number("tolerance_m", &c.tolerance_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Number("contact_margin_m", &c.contact_margin_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Integer("max_passes_per_finger", &c.max_passes_per_finger, 1, 1000));
      FS_RETURN_IF_ERROR(
          g.Number("palm_fraction_of_first_bone", &c.palm_fraction_of_first_bone, 0, 0.999));
      FS_RETURN_IF_ERROR(g.Number("accept_ratio", &c.accept_ratio, 1e-6, 1));
      FS_RETURN_IF_ERROR(g.Integer("opening_steps", &c.opening_steps, 0, 64));
      FS_RETURN_IF_ERROR(g.Integer("capsule_samples", &c.capsule.samples, 2, 1000));
      FS_RETURN_IF_ERROR(g.Integer("capsule_refine_steps", &c.capsule.refine_steps, 0, 200));
      FS_RETURN_IF_ERROR(g.Integer("ik_max_iterations", &c.ik.max_iterations, 1, 10000));
      FS_RETURN_IF_ERROR(g.Number("ik_tolerance_m", &c.ik.tolerance_m, 1e-9, 1));
      FS_RETURN_IF_ERROR(g.Finish());
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("hand_model"));
    if (o != nullptr) {
      JsonFields g(*o, f.Context("hand_model"));
      FS_RETURN_IF_ERROR(g.Number("radius_scale", &p.hand_model.radius_scale, 1e-3, 100));
      FS_RETURN_IF_ERROR(g.Number("tip_length_ratio", &p.hand_model.tip_length_ratio, 1e-3, 10));
      FS_RETURN_IF_ERROR(g.Number("tip_length_m", &p.hand_model.tip_length_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Finish());
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("features"));
    if (o != nullptr) {
      FS_ASSIGN_OR_RETURN(p.features, FeatureSpec::FromJsonObject(*o, f.Context("features")));
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("index"));
    if (o != nullptr) {
      FS_ASSIGN_OR_RETURN(p.knn, KnnParamsFromJson(*o, f.Context("index")));
    }
  }
  FS_RETURN_IF_ERROR(f.Integer("variant_stride", &p.variant_stride, 1, 64));
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("distance_grid"));
    if (o != nullptr) {
      JsonFields g(*o, f.Context("distance_grid"));
      GeometryOptions& geo = p.canonical_geometry;
      FS_RETURN_IF_ERROR(g.Bool("enabled", &geo.distance_grid));
      FS_RETURN_IF_ERROR(g.Number("cell_m", &geo.grid.cell_m, 1e-5, 1));
      FS_RETURN_IF_ERROR(g.Number("margin_m", &geo.grid.margin_m, 0, 1));
      FS_RETURN_IF_ERROR(g.Integer("max_points", &geo.grid.max_points, 8, 1 << 28));
      FS_RETURN_IF_ERROR(g.Finish());
    }
  }
  FS_RETURN_IF_ERROR(f.Finish());
  FS_RETURN_IF_ERROR(WithContext(p.Validate(), context));
  return p;
}

int Manifest::FindClass(const std::string& name) const {
  for (size_t i = 0; i < classes.size(); ++i) {
    if (classes[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<Manifest> LoadManifest(const std::string& path) {
  FS_ASSIGN_OR_RETURN(std::string text, ReadTextFile(path, size_t{64} << 20));
  return ParseManifest(text, path);
}

absl::StatusOr<Manifest> ParseManifest(std::string_view text, const std::string& path) {
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(text, path));
  Manifest m;
  m.path = path;
  m.base_dir = DirName(path);
  m.text = std::string(text);
  JsonFields f(j, path);
  std::string schema, description;
  FS_RETURN_IF_ERROR(f.String("$schema", &schema));
  FS_RETURN_IF_ERROR(f.String("name", &m.name));
  FS_RETURN_IF_ERROR(f.String("description", &description));
  FS_RETURN_IF_ERROR(f.Object("generator").status());
  // Takes.
  if (!j.contains("takes") || !j["takes"].is_array() || j["takes"].empty()) {
    return absl::InvalidArgumentError(path + ": takes: must be a non-empty list");
  }
  const nlohmann::json& takes = j["takes"];
  for (size_t i = 0; i < takes.size(); ++i) {
    const std::string where = absl::StrCat(path, ": takes[", i, "]");
    JsonFields t(takes[i], where);
    ManifestTake mt;
    std::string file;
    FS_RETURN_IF_ERROR(t.String("file", &file));
    FS_RETURN_IF_ERROR(t.String("split", &mt.split));
    FS_ASSIGN_OR_RETURN(const nlohmann::json* inline_take, t.Object("take"));
    FS_RETURN_IF_ERROR(t.Finish());
    if (mt.split != "train" && mt.split != "eval") {
      return absl::InvalidArgumentError(where + ": split: \"" + mt.split +
                                        "\" is not train or eval");
    }
    if (file.empty() == (inline_take == nullptr)) {
      return absl::InvalidArgumentError(where + ": give exactly one of \"file\" and \"take\"");
    }
    if (inline_take != nullptr) {
      mt.inline_json = inline_take->dump();
      mt.name = absl::StrCat(path, ": takes[", i, "].take");
    } else {
      mt.file = ResolvePath(m.base_dir, file);
      mt.name = mt.file;
    }
    m.takes.push_back(std::move(mt));
  }
  // Classes.
  if (!j.contains("classes") || !j["classes"].is_object() || j["classes"].empty()) {
    return absl::InvalidArgumentError(path + ": classes: must be a non-empty object");
  }
  for (auto it = j["classes"].begin(); it != j["classes"].end(); ++it) {
    const std::string where = path + ": classes." + it.key();
    if (!ValidClassName(it.key())) {
      return absl::InvalidArgumentError(where +
                                        ": class names are 1–64 characters of [A-Za-z0-9_.-]");
    }
    JsonFields c(it.value(), where);
    ManifestClass mc;
    mc.name = it.key();
    FS_RETURN_IF_ERROR(c.String("mesh", &mc.mesh_as_written));
    FS_RETURN_IF_ERROR(c.Number("unit_scale", &mc.unit_scale, 1e-9, 1e9));
    FS_RETURN_IF_ERROR(c.Finish());
    if (mc.mesh_as_written.empty()) return absl::InvalidArgumentError(where + ": mesh: missing");
    mc.mesh = ResolvePath(m.base_dir, mc.mesh_as_written);
    m.classes.push_back(std::move(mc));
  }
  std::sort(m.classes.begin(), m.classes.end(),
            [](const ManifestClass& a, const ManifestClass& b) { return a.name < b.name; });
  // Build parameters.
  nlohmann::json build = j.contains("build") ? j["build"] : nlohmann::json();
  FS_ASSIGN_OR_RETURN(m.build, ParseBuildParams(build, path + ": build"));
  // Mark the members handled above and reject the rest.
  for (const char* key : {"takes", "classes", "build"}) f.Mark(key);
  FS_RETURN_IF_ERROR(f.Finish());
  return m;
}

}  // namespace fingersynth::ingest
