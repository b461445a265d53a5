#include "ingest/manifest.h"

#include <algorithm>
#include <cctype>

#include "core/file_io.h"
#include "core/json_util.h"
#include "core/options_json.h"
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
  FS_RETURN_IF_ERROR(WithContext(contact_sensors.Validate(), "build.contact_sensors"));
  if (variant_stride < 1 || variant_stride > 64) {
    return absl::InvalidArgumentError("build.variant_stride must be in [1, 64]");
  }
  return absl::OkStatus();
}

std::string BuildParams::ToJson() const {
  nlohmann::json j = {{"splits", splits},
                      {"segmentation", SegmentationOptionsToJson(segmentation)},
                      {"correction", CorrectionOptionsToJson(correction)},
                      {"hand_model", HandModelOptionsToJson(hand_model)},
                      {"features", FeatureJson(features)},
                      {"index", nlohmann::json::parse(KnnParamsToJson(knn))},
                      {"variant_stride", variant_stride},
                      {"contact_sensors", ContactSensorOptionsToJson(contact_sensors)},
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
      FS_RETURN_IF_ERROR(
          SegmentationOptionsFromJson(*o, f.Context("segmentation"), &p.segmentation));
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("correction"));
    if (o != nullptr) {
      FS_RETURN_IF_ERROR(CorrectionOptionsFromJson(*o, f.Context("correction"), &p.correction));
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("hand_model"));
    if (o != nullptr) {
      FS_RETURN_IF_ERROR(HandModelOptionsFromJson(*o, f.Context("hand_model"), &p.hand_model));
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
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("contact_sensors"));
    if (o != nullptr) {
      FS_RETURN_IF_ERROR(
          ContactSensorOptionsFromJson(*o, f.Context("contact_sensors"), &p.contact_sensors));
    }
  }
  {
    FS_ASSIGN_OR_RETURN(const nlohmann::json* o, f.Object("distance_grid"));
    if (o != nullptr) {
      JsonFields g(*o, f.Context("distance_grid"));
      GeometryOptions& geo = p.canonical_geometry;
      FS_RETURN_IF_ERROR(g.Bool("enabled", &geo.distance_grid));
      FS_RETURN_IF_ERROR(g.Number("cell_m", &geo.grid.cell_m, 1e-5, 1));
      FS_RETURN_IF_ERROR(g.Number("margin_m", &geo.grid.margin_m, 0, 1));
      // At most 2^23 corners (16 times the default; 32 MiB of distances and ~2^23 exact distance
      // queries per mesh): 2^28 was allowed and a grid that size ran for many minutes.
      FS_RETURN_IF_ERROR(g.Integer("max_points", &geo.grid.max_points, 8, 1 << 23));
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

absl::StatusOr<Take> LoadManifestTake(const Manifest& manifest, const ManifestTake& take,
                                      const TakeLoadOptions& options) {
  return take.inline_json.empty()
             ? LoadTake(take.file, options)
             : ParseTake(take.inline_json, take.name, manifest.base_dir, options);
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
