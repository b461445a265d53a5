#include "core/take.h"

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <set>

#include "core/analytic_geometry.h"
#include "core/graft.h"
#include "core/json_util.h"

namespace fingersynth {
namespace {

using nlohmann::json;

// Field-path error helper: "<file>: <path>: <what>".
struct Ctx {
  const std::string& file;
  absl::Status Error(const std::string& field, const std::string& what) const {
    return absl::InvalidArgumentError(absl::StrCat(file, ": ", field, ": ", what));
  }
};

absl::StatusOr<double> GetScale(const Ctx& ctx, const json& obj, const std::string& field,
                                double fallback) {
  if (!obj.contains("unit_scale")) return fallback;
  const json& v = obj["unit_scale"];
  // Micrometres to kilometres per file unit: beyond, no capture means it (1e300 was accepted and
  // made the output non-finite; found by scripts/probe_reliability.py).
  constexpr double kMinScale = 1e-6, kMaxScale = 1e3;
  if (!v.is_number() || !(v.get<double>() >= kMinScale && v.get<double>() <= kMaxScale)) {
    return ctx.Error(field + ".unit_scale",
                     "must be a number in [1e-06, 1000] (metres per file unit)");
  }
  return v.get<double>();
}

absl::StatusOr<std::string> GetString(const Ctx& ctx, const json& obj, const std::string& key,
                                      const std::string& field) {
  if (!obj.contains(key)) return ctx.Error(field + "." + key, "required");
  if (!obj[key].is_string() || obj[key].get<std::string>().empty()) {
    return ctx.Error(field + "." + key, "must be a non-empty string");
  }
  return obj[key].get<std::string>();
}

absl::Status CheckKeys(const Ctx& ctx, const json& obj, const std::string& field,
                       std::initializer_list<std::string_view> allowed) {
  for (const auto& [key, value] : obj.items()) {
    bool ok = false;
    for (auto a : allowed) ok = ok || key == a;
    if (!ok) return ctx.Error(field.empty() ? key : field + "." + key, "unknown field");
  }
  return absl::OkStatus();
}

absl::StatusOr<Iso3> GetTransform(const Ctx& ctx, const json& obj, const std::string& field) {
  Iso3 t = Iso3::Identity();
  if (obj.contains("translation")) {
    const json& v = obj["translation"];
    if (!v.is_array() || v.size() != 3)
      return ctx.Error(field + ".translation", "must be [x, y, z] in metres");
    Vec3 x;
    for (int i = 0; i < 3; ++i) {
      if (!v[i].is_number() || !std::isfinite(v[i].get<double>())) {
        return ctx.Error(absl::StrCat(field, ".translation[", i, "]"), "must be a finite number");
      }
      x[i] = v[i].get<double>();
    }
    t.translation() = x;
  }
  if (obj.contains("rotation_wxyz")) {
    const json& v = obj["rotation_wxyz"];
    if (!v.is_array() || v.size() != 4)
      return ctx.Error(field + ".rotation_wxyz", "must be [w, x, y, z]");
    double q[4];
    for (int i = 0; i < 4; ++i) {
      if (!v[i].is_number() || !std::isfinite(v[i].get<double>())) {
        return ctx.Error(absl::StrCat(field, ".rotation_wxyz[", i, "]"), "must be a finite number");
      }
      q[i] = v[i].get<double>();
    }
    Quat r(q[0], q[1], q[2], q[3]);
    if (r.norm() < 1e-9) return ctx.Error(field + ".rotation_wxyz", "zero-norm quaternion");
    t.linear() = r.normalized().toRotationMatrix();
  }
  return t;
}

// An analytic collider shape (core/analytic_geometry.h), sizes in metres:
// {"type": "sphere", "radius": R} or {"type": "capsule", "radius": R, "length": L}.
absl::StatusOr<std::shared_ptr<const ColliderGeometry>> ParseShape(const Ctx& ctx, const json& s,
                                                                   const std::string& field) {
  if (!s.is_object()) return ctx.Error(field, "must be an object {type: sphere | capsule, ...}");
  FS_ASSIGN_OR_RETURN(const std::string type, GetString(ctx, s, "type", field));
  auto size = [&](const char* key) -> absl::StatusOr<double> {
    const std::string f = field + "." + key;
    if (!s.contains(key)) return ctx.Error(f, "required (metres)");
    if (!s[key].is_number() || !std::isfinite(s[key].get<double>())) {
      return ctx.Error(f, "must be a finite number (metres)");
    }
    return s[key].get<double>();
  };
  auto built = [&](auto geometry) -> absl::StatusOr<std::shared_ptr<const ColliderGeometry>> {
    if (!geometry.ok()) return ctx.Error(field, std::string(geometry.status().message()));
    return std::shared_ptr<const ColliderGeometry>(*std::move(geometry));
  };
  if (type == "sphere") {
    FS_RETURN_IF_ERROR(CheckKeys(ctx, s, field, {"type", "radius"}));
    FS_ASSIGN_OR_RETURN(const double radius, size("radius"));
    return built(SphereGeometry::Build(radius));
  }
  if (type == "capsule") {
    FS_RETURN_IF_ERROR(CheckKeys(ctx, s, field, {"type", "radius", "length"}));
    FS_ASSIGN_OR_RETURN(const double radius, size("radius"));
    FS_ASSIGN_OR_RETURN(const double length, size("length"));
    return built(CapsuleGeometry::Build(radius, length));
  }
  return ctx.Error(field + ".type", "must be sphere or capsule, got '" + type + "'");
}

}  // namespace

absl::StatusOr<ResolvedHand> ResolveTakeHand(const HandMap& map, const Motion& motion) {
  FS_ASSIGN_OR_RETURN(ResolvedHand r, ResolveHandMap(map, motion.skeleton()));
  if (!map.mirrored) r.mirrored = MirroredByCurl(motion, r).value_or(false);
  return r;
}

Iso3 Take::ColliderPose(int c, int frame) const {
  const Collider& col = colliders[c];
  switch (col.pose.kind) {
    case ColliderPoseSource::Kind::kStatic:
      return col.pose.offset;
    case ColliderPoseSource::Kind::kJoint:
      return motions[col.pose.motion].motion->GlobalTransform(frame, col.pose.joint) *
             col.pose.offset;
    case ColliderPoseSource::Kind::kTrack:
      return col.pose.track->GlobalTransform(frame, 0) * col.pose.offset;
  }
  return col.pose.offset;
}

absl::Status Take::Validate() const {
  if (motions.empty())
    return absl::InvalidArgumentError(absl::StrCat(source, ": a take needs at least one motion"));
  const int frames = num_frames();
  const double dt = frame_time();
  auto check = [&](const Motion& m, const std::string& what) -> absl::Status {
    if (m.num_frames() != frames) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": ", what, " has ", m.num_frames(),
                                                     " frames but ", motions.front().path, " has ",
                                                     frames));
    }
    if (std::abs(m.frame_time() - dt) > 1e-6 * dt) {
      return absl::InvalidArgumentError(absl::StrCat(source, ": ", what, " has frame time ",
                                                     m.frame_time(), " s but ",
                                                     motions.front().path, " has ", dt, " s"));
    }
    return absl::OkStatus();
  };
  for (const TakeMotion& m : motions) FS_RETURN_IF_ERROR(check(*m.motion, m.path));
  std::set<std::string> names;
  for (const Collider& c : colliders) {
    if (!names.insert(c.name).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": collider name '", c.name, "' used twice"));
    }
    if (!c.geometry)
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": collider '", c.name, "' has no geometry"));
    if (c.pose.kind == ColliderPoseSource::Kind::kTrack) {
      if (!c.pose.track)
        return absl::InvalidArgumentError(
            absl::StrCat(source, ": collider '", c.name, "' has no track"));
      FS_RETURN_IF_ERROR(check(*c.pose.track, c.pose.track_path));
    }
    if (c.pose.kind == ColliderPoseSource::Kind::kJoint &&
        (c.pose.motion < 0 || c.pose.motion >= static_cast<int>(motions.size()) ||
         c.pose.joint < 0 ||
         c.pose.joint >= motions[c.pose.motion].motion->skeleton().num_joints())) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": collider '", c.name, "' names a missing joint"));
    }
  }
  for (const TakeHand& h : hands) {
    if (h.motion < 0 || h.motion >= static_cast<int>(motions.size())) {
      return absl::InvalidArgumentError(
          absl::StrCat(source, ": a hand refers to a missing motion"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Take> ParseTake(std::string_view text, const std::string& name,
                               const std::string& base_dir, const TakeLoadOptions& options) {
  const Ctx ctx{name};
  FS_ASSIGN_OR_RETURN(json root, ParseJson(text, name));
  if (!root.is_object())
    return absl::InvalidArgumentError(absl::StrCat(name, ": a take is a JSON object"));
  FS_RETURN_IF_ERROR(CheckKeys(ctx, root, "",
                               {"$schema", "name", "unit_scale", "motions", "hands", "colliders",
                                "split", "tags", "description", "annotations"}));
  Take take;
  take.source = name;
  if (root.contains("name")) {
    if (!root["name"].is_string()) return ctx.Error("name", "must be a string");
    take.name = root["name"].get<std::string>();
  } else {
    take.name = std::filesystem::path(name).stem().string();
  }
  FS_ASSIGN_OR_RETURN(const double default_scale, GetScale(ctx, root, "", 1.0));

  // Motions.
  if (!root.contains("motions") || !root["motions"].is_array() || root["motions"].empty()) {
    return ctx.Error("motions", "required: a non-empty array of {id, file}");
  }
  for (size_t i = 0; i < root["motions"].size(); ++i) {
    const json& m = root["motions"][i];
    const std::string field = absl::StrCat("motions[", i, "]");
    if (!m.is_object()) return ctx.Error(field, "must be an object {id, file, unit_scale}");
    FS_RETURN_IF_ERROR(CheckKeys(ctx, m, field, {"id", "file", "unit_scale"}));
    TakeMotion tm;
    FS_ASSIGN_OR_RETURN(tm.id, GetString(ctx, m, "id", field));
    FS_ASSIGN_OR_RETURN(const std::string file, GetString(ctx, m, "file", field));
    tm.path = ResolvePath(base_dir, file);
    FS_ASSIGN_OR_RETURN(tm.unit_scale, GetScale(ctx, m, field, default_scale));
    for (const TakeMotion& other : take.motions) {
      if (other.id == tm.id) return ctx.Error(field + ".id", "'" + tm.id + "' used twice");
    }
    BvhReadOptions bvh = options.bvh;
    bvh.unit_scale = tm.unit_scale;
    auto motion = ReadBvh(tm.path, bvh);
    if (!motion.ok()) return WithContext(motion.status(), absl::StrCat(name, ": ", field, ".file"));
    tm.motion = std::make_shared<Motion>(*std::move(motion));
    take.motions.push_back(std::move(tm));
  }
  auto find_motion = [&](const std::string& id) -> int {
    for (size_t i = 0; i < take.motions.size(); ++i) {
      if (take.motions[i].id == id) return static_cast<int>(i);
    }
    return -1;
  };

  // Hands.
  if (root.contains("hands")) {
    if (!root["hands"].is_array()) return ctx.Error("hands", "must be an array");
    for (size_t i = 0; i < root["hands"].size(); ++i) {
      const json& h = root["hands"][i];
      const std::string field = absl::StrCat("hands[", i, "]");
      if (!h.is_object()) return ctx.Error(field, "must be an object {side, motion, hand_map}");
      FS_RETURN_IF_ERROR(CheckKeys(ctx, h, field, {"side", "motion", "hand_map"}));
      TakeHand th;
      FS_ASSIGN_OR_RETURN(const std::string side, GetString(ctx, h, "side", field));
      auto parsed_side = ParseSide(side);
      if (!parsed_side.ok())
        return ctx.Error(field + ".side", std::string(parsed_side.status().message()));
      th.side = *parsed_side;
      std::string motion_id = take.motions.front().id;
      if (h.contains("motion")) {
        FS_ASSIGN_OR_RETURN(motion_id, GetString(ctx, h, "motion", field));
      }
      th.motion = find_motion(motion_id);
      if (th.motion < 0)
        return ctx.Error(field + ".motion", "no motion with id '" + motion_id + "'");
      const Skeleton& sk = take.motions[th.motion].motion->skeleton();
      if (!h.contains("hand_map") || (h["hand_map"].is_string() && h["hand_map"] == "auto")) {
        // A skeleton with a side-less hand (ManipNet's one hand per file) takes the side from here.
        const bool sideless = sk.Find("WRIST") >= 0;
        auto map = DetectHandMap(sk, th.side, /*side_in_names=*/!sideless);
        if (!map.ok())
          return WithContext(map.status(), absl::StrCat(name, ": ", field, ".hand_map"));
        th.map = *map;
      } else if (h["hand_map"].is_string()) {
        const std::string path = ResolvePath(base_dir, h["hand_map"].get<std::string>());
        FS_ASSIGN_OR_RETURN(const std::string text_map, ReadTextFile(path, 1 << 20));
        auto map = ParseHandMapJson(text_map, path);
        if (!map.ok())
          return WithContext(map.status(), absl::StrCat(name, ": ", field, ".hand_map"));
        th.map = *map;
      } else if (h["hand_map"].is_object()) {
        auto map =
            ParseHandMapJson(h["hand_map"].dump(), absl::StrCat(name, ": ", field, ".hand_map"));
        if (!map.ok()) return map.status();
        th.map = *map;
      } else {
        return ctx.Error(field + ".hand_map",
                         "must be \"auto\", a file name or an inline hand map object");
      }
      if (th.map.side != th.side) {
        return ctx.Error(field + ".hand_map", "its side differs from the hand's side");
      }
      auto resolved = ResolveTakeHand(th.map, *take.motions[th.motion].motion);
      if (!resolved.ok()) {
        return WithContext(resolved.status(), absl::StrCat(name, ": ", field, " (",
                                                           take.motions[th.motion].path, ")"));
      }
      th.resolved = *resolved;
      for (const TakeHand& other : take.hands) {
        if (other.side == th.side)
          return ctx.Error(field + ".side", "two hands with the same side");
      }
      take.hands.push_back(std::move(th));
    }
  }

  // Colliders.
  if (root.contains("colliders")) {
    if (!root["colliders"].is_array()) return ctx.Error("colliders", "must be an array");
    for (size_t i = 0; i < root["colliders"].size(); ++i) {
      const json& c = root["colliders"][i];
      const std::string field = absl::StrCat("colliders[", i, "]");
      if (!c.is_object()) return ctx.Error(field, "must be an object {name, class, mesh, pose}");
      FS_RETURN_IF_ERROR(
          CheckKeys(ctx, c, field, {"name", "class", "mesh", "shape", "unit_scale", "pose"}));
      Collider col;
      FS_ASSIGN_OR_RETURN(col.class_name, GetString(ctx, c, "class", field));
      col.name = col.class_name;
      if (c.contains("name")) {
        FS_ASSIGN_OR_RETURN(col.name, GetString(ctx, c, "name", field));
      }
      if (c.contains("mesh") == c.contains("shape")) {
        return ctx.Error(field, "needs exactly one of mesh (a file) and shape (an analytic shape)");
      }
      if (c.contains("shape")) {
        if (c.contains("unit_scale")) {
          return ctx.Error(field + ".unit_scale", "applies to mesh files (shape sizes are metres)");
        }
        FS_ASSIGN_OR_RETURN(col.geometry, ParseShape(ctx, c["shape"], field + ".shape"));
      } else {
        FS_ASSIGN_OR_RETURN(const std::string mesh, GetString(ctx, c, "mesh", field));
        col.mesh_path = ResolvePath(base_dir, mesh);
        MeshLoadOptions mo = options.mesh;
        FS_ASSIGN_OR_RETURN(mo.unit_scale, GetScale(ctx, c, field, default_scale));
        absl::StatusOr<std::shared_ptr<const MeshGeometry>> geometry;
        if (options.mesh_cache) {
          geometry = options.mesh_cache->Get(col.mesh_path, mo, options.geometry);
        } else {
          auto loaded = LoadMesh(col.mesh_path, mo);
          geometry = loaded.ok() ? MeshGeometry::Build(*std::move(loaded), options.geometry)
                                 : loaded.status();
        }
        if (!geometry.ok())
          return WithContext(geometry.status(), absl::StrCat(name, ": ", field, ".mesh"));
        col.geometry = *geometry;
      }
      if (!c.contains("pose") || !c["pose"].is_object()) {
        return ctx.Error(field + ".pose", "required object {type: static | joint | track, ...}");
      }
      const json& p = c["pose"];
      const std::string pf = field + ".pose";
      FS_ASSIGN_OR_RETURN(const std::string type, GetString(ctx, p, "type", pf));
      FS_ASSIGN_OR_RETURN(col.pose.offset, GetTransform(ctx, p, pf));
      if (type == "static") {
        FS_RETURN_IF_ERROR(CheckKeys(ctx, p, pf, {"type", "translation", "rotation_wxyz"}));
        col.pose.kind = ColliderPoseSource::Kind::kStatic;
      } else if (type == "joint") {
        FS_RETURN_IF_ERROR(
            CheckKeys(ctx, p, pf, {"type", "motion", "joint", "translation", "rotation_wxyz"}));
        col.pose.kind = ColliderPoseSource::Kind::kJoint;
        std::string motion_id = take.motions.front().id;
        if (p.contains("motion")) {
          FS_ASSIGN_OR_RETURN(motion_id, GetString(ctx, p, "motion", pf));
        }
        col.pose.motion = find_motion(motion_id);
        if (col.pose.motion < 0)
          return ctx.Error(pf + ".motion", "no motion with id '" + motion_id + "'");
        FS_ASSIGN_OR_RETURN(col.pose.joint_name, GetString(ctx, p, "joint", pf));
        col.pose.joint = take.motions[col.pose.motion].motion->skeleton().Find(col.pose.joint_name);
        if (col.pose.joint < 0) {
          return ctx.Error(pf + ".joint", "no joint '" + col.pose.joint_name + "' in " +
                                              take.motions[col.pose.motion].path);
        }
      } else if (type == "track") {
        FS_RETURN_IF_ERROR(
            CheckKeys(ctx, p, pf, {"type", "file", "unit_scale", "translation", "rotation_wxyz"}));
        col.pose.kind = ColliderPoseSource::Kind::kTrack;
        FS_ASSIGN_OR_RETURN(const std::string file, GetString(ctx, p, "file", pf));
        col.pose.track_path = ResolvePath(base_dir, file);
        BvhReadOptions bvh = options.bvh;
        FS_ASSIGN_OR_RETURN(bvh.unit_scale, GetScale(ctx, p, pf, default_scale));
        auto track = ReadBvh(col.pose.track_path, bvh);
        if (!track.ok()) return WithContext(track.status(), absl::StrCat(name, ": ", pf, ".file"));
        col.pose.track = std::make_shared<const Motion>(*std::move(track));
      } else {
        return ctx.Error(pf + ".type", "must be static, joint or track, got '" + type + "'");
      }
      take.colliders.push_back(std::move(col));
    }
  }
  FS_RETURN_IF_ERROR(take.Validate());
  return take;
}

absl::StatusOr<Take> LoadTake(const std::string& path, const TakeLoadOptions& options) {
  FS_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(path, 64 << 20));
  return ParseTake(text, path, DirName(path), options);
}

}  // namespace fingersynth
