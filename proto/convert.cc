#include "proto/convert.h"

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "core/mesh.h"
#include "synth/option_table.h"

namespace fingersynth::proto {
namespace {

absl::Status Invalid(const std::string& field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

absl::StatusOr<ChannelType> ChannelFromName(const std::string& name, const std::string& field) {
  for (int c = 0; c < 6; ++c) {
    const auto type = static_cast<ChannelType>(c);
    if (name == ChannelName(type)) return type;
  }
  return Invalid(field, "unknown channel '" + name +
                            "' (Xposition, Yposition, Zposition, Xrotation, Yrotation, Zrotation)");
}

}  // namespace

void Vec3ToProto(const Vec3& v, pb::Vec3* out) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

absl::StatusOr<Vec3> Vec3FromProto(const pb::Vec3& v, const std::string& field) {
  const Vec3 out(v.x(), v.y(), v.z());
  if (!out.allFinite()) return Invalid(field, "not a finite vector");
  return out;
}

void TransformToProto(const Iso3& t, pb::Transform* out) {
  out->clear_m();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) out->add_m(t.matrix()(r, c));
  }
}

absl::StatusOr<Iso3> TransformFromProto(const pb::Transform& t, const std::string& field) {
  if (t.m_size() != 12) {
    return Invalid(field + ".m",
                   absl::StrCat("needs 12 values (3 × 4, row-major), got ", t.m_size()));
  }
  Iso3 out = Iso3::Identity();
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      const double v = t.m(4 * r + c);
      if (!std::isfinite(v))
        return Invalid(field + ".m", absl::StrCat("value ", 4 * r + c, " is not finite"));
      out.matrix()(r, c) = v;
    }
  }
  const Eigen::Matrix3d rtr = out.linear().transpose() * out.linear();
  if ((rtr - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() > 1e-6 ||
      out.linear().determinant() < 0) {
    return Invalid(field + ".m",
                   "the rotation part is not a rotation (orthonormal, determinant 1)");
  }
  return out;
}

void SkeletonToProto(const Skeleton& skeleton, pb::Skeleton* out) {
  out->Clear();
  for (const Joint& j : skeleton.joints()) {
    pb::Joint* pj = out->add_joints();
    pj->set_name(j.name);
    pj->set_parent(j.parent);
    Vec3ToProto(j.offset, pj->mutable_offset());
    for (ChannelType c : j.channels) pj->add_channels(ChannelName(c));
    if (j.end_site) Vec3ToProto(*j.end_site, pj->mutable_end_site());
  }
}

void MotionToProto(const Motion& motion, const std::string& id, pb::Motion* out) {
  out->Clear();
  out->set_id(id);
  out->set_frame_time_s(motion.frame_time());
  out->set_num_frames(motion.num_frames());
  SkeletonToProto(motion.skeleton(), out->mutable_skeleton());
  const Motion::ChannelMatrix& ch = motion.channels();  // row-major, as the message
  out->mutable_channels()->Resize(static_cast<int>(ch.size()), 0.0);
  std::copy(ch.data(), ch.data() + ch.size(), out->mutable_channels()->mutable_data());
}

absl::Status ChannelsFromProto(const google::protobuf::RepeatedField<double>& values, int frames,
                               const Skeleton& skeleton, const std::string& field,
                               Motion::ChannelMatrix* out) {
  const int cols = skeleton.num_channels();
  const int64_t expected = static_cast<int64_t>(frames) * cols;
  if (values.size() != expected) {
    return Invalid(field, absl::StrCat("has ", values.size(), " values, expected ", frames,
                                       " frames × ", cols, " channels = ", expected));
  }
  out->resize(frames, cols);  // after the size check: the message's values bound the allocation
  std::copy(values.begin(), values.end(), out->data());
  if (out->allFinite()) return absl::OkStatus();
  for (int t = 0; t < frames; ++t) {
    for (int c = 0; c < cols; ++c) {
      if (std::isfinite((*out)(t, c))) continue;
      // Name the joint and channel.
      std::string what = absl::StrCat("channel ", c);
      for (const Joint& j : skeleton.joints()) {
        if (c >= j.first_channel && c < j.first_channel + static_cast<int>(j.channels.size())) {
          what = absl::StrCat("channel ", c, " (", ChannelName(j.channels[c - j.first_channel]),
                              " of joint '", j.name, "')");
        }
      }
      return Invalid(field, absl::StrCat("frame ", t, ", ", what, " is not a finite number"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Skeleton> SkeletonFromProto(const pb::Skeleton& sk, const std::string& field,
                                           const TakeLimits& limits) {
  if (sk.joints_size() == 0) return Invalid(field, "has no joints");
  if (sk.joints_size() > limits.max_joints) {
    return absl::ResourceExhaustedError(absl::StrCat(
        field, ": ", sk.joints_size(), " joints, above the limit of ", limits.max_joints));
  }
  std::vector<Joint> joints;
  std::set<std::string> names;
  for (int i = 0; i < sk.joints_size(); ++i) {
    const pb::Joint& pj = sk.joints(i);
    const std::string jf = absl::StrCat(field, ".joints[", i, "]");
    Joint j;
    j.name = pj.name();
    if (j.name.empty()) return Invalid(jf + ".name", "empty");
    if (!names.insert(j.name).second) return Invalid(jf + ".name", "'" + j.name + "' used twice");
    if (pj.parent() < -1 || pj.parent() >= i) {
      return Invalid(jf + ".parent",
                     absl::StrCat(pj.parent(), " must be -1 or the index of an earlier joint"));
    }
    j.parent = pj.parent();
    FS_ASSIGN_OR_RETURN(j.offset, Vec3FromProto(pj.offset(), jf + ".offset"));
    if (pj.channels_size() > 6) return Invalid(jf + ".channels", "more than 6 channels");
    std::set<int> seen;
    for (int c = 0; c < pj.channels_size(); ++c) {
      FS_ASSIGN_OR_RETURN(const ChannelType t,
                          ChannelFromName(pj.channels(c), absl::StrCat(jf, ".channels[", c, "]")));
      if (!seen.insert(static_cast<int>(t)).second) {
        return Invalid(absl::StrCat(jf, ".channels[", c, "]"),
                       "'" + pj.channels(c) + "' used twice");
      }
      j.channels.push_back(t);
    }
    if (pj.has_end_site()) {
      FS_ASSIGN_OR_RETURN(Vec3 e, Vec3FromProto(pj.end_site(), jf + ".end_site"));
      j.end_site = e;
    }
    joints.push_back(std::move(j));
  }
  return Skeleton(std::move(joints));
}

absl::StatusOr<Motion> MotionFromProto(const pb::Motion& m, const std::string& field,
                                       const TakeLimits& limits) {
  FS_ASSIGN_OR_RETURN(Skeleton skeleton,
                      SkeletonFromProto(m.skeleton(), field + ".skeleton", limits));
  if (!(m.frame_time_s() > 0) || !std::isfinite(m.frame_time_s())) {
    return Invalid(field + ".frame_time_s", "must be a finite number > 0");
  }
  if (m.num_frames() <= 0)
    return Invalid(field + ".num_frames", "a motion needs at least one frame");
  if (m.num_frames() > limits.max_frames) {
    return absl::ResourceExhaustedError(absl::StrCat(
        field, ".num_frames: ", m.num_frames(), " frames, above the limit of ", limits.max_frames));
  }
  Motion::ChannelMatrix ch;
  FS_RETURN_IF_ERROR(
      ChannelsFromProto(m.channels(), m.num_frames(), skeleton, field + ".channels", &ch));
  return Motion(std::move(skeleton), m.frame_time_s(), std::move(ch));
}

void MeshToProto(const TriangleMesh& mesh, pb::Mesh* out) {
  out->Clear();
  out->mutable_vertices()->Reserve(static_cast<int>(3 * mesh.vertices.size()));
  for (const Vec3& v : mesh.vertices) {
    out->add_vertices(v.x());
    out->add_vertices(v.y());
    out->add_vertices(v.z());
  }
  out->mutable_faces()->Reserve(static_cast<int>(3 * mesh.faces.size()));
  for (const Eigen::Vector3i& f : mesh.faces) {
    for (int k = 0; k < 3; ++k) out->add_faces(f[k]);
  }
}

absl::StatusOr<TriangleMesh> MeshFromProto(const pb::Mesh& m, const std::string& field,
                                           const TakeLimits& limits) {
  if (m.vertices_size() % 3 != 0) return Invalid(field + ".vertices", "needs 3 values per vertex");
  if (m.faces_size() % 3 != 0) return Invalid(field + ".faces", "needs 3 indices per triangle");
  const int nv = m.vertices_size() / 3, nf = m.faces_size() / 3;
  if (nv > limits.max_mesh_vertices || nf > limits.max_mesh_faces) {
    return absl::ResourceExhaustedError(
        absl::StrCat(field, ": ", nv, " vertices / ", nf, " faces, above the limits of ",
                     limits.max_mesh_vertices, " / ", limits.max_mesh_faces));
  }
  if (nf == 0) return Invalid(field + ".faces", "a mesh needs at least one triangle");
  TriangleMesh mesh;
  mesh.source = field;
  mesh.vertices.resize(nv);
  for (int i = 0; i < nv; ++i) {
    mesh.vertices[i] = Vec3(m.vertices(3 * i), m.vertices(3 * i + 1), m.vertices(3 * i + 2));
    if (!mesh.vertices[i].allFinite())
      return Invalid(field + ".vertices", absl::StrCat("vertex ", i, " is not finite"));
  }
  mesh.faces.resize(nf);
  for (int f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int idx = m.faces(3 * f + k);
      if (idx < 0 || idx >= nv) {
        return Invalid(field + ".faces",
                       absl::StrCat("triangle ", f, " refers to vertex ", idx, " of ", nv));
      }
      mesh.faces[f][k] = idx;
    }
  }
  return mesh;
}

void HandMapToProto(const HandMap& map, Side side, const std::string& motion_id,
                    pb::HandSpec* out) {
  out->Clear();
  out->set_side(SideName(side));
  out->set_motion(motion_id);
  out->set_wrist(map.wrist);
  const std::array<google::protobuf::RepeatedPtrField<std::string>*, kNumFingers> chains = {
      out->mutable_thumb(), out->mutable_index(), out->mutable_middle(), out->mutable_ring(),
      out->mutable_pinky()};
  bool any_tip = false;
  for (int f = 0; f < kNumFingers; ++f) {
    for (const std::string& j : map.fingers[f]) chains[f]->Add(std::string(j));
    any_tip = any_tip || !map.tips[f].empty();
  }
  if (any_tip) {
    for (int f = 0; f < kNumFingers; ++f) out->add_tips(map.tips[f]);
  }
  if (map.mirrored) out->set_mirrored(*map.mirrored);
}

void TakeToProto(const Take& take, pb::Take* out) {
  out->Clear();
  out->set_name(take.name);
  for (const TakeMotion& m : take.motions) MotionToProto(*m.motion, m.id, out->add_motions());
  for (const TakeHand& h : take.hands) {
    HandMapToProto(h.map, h.side, take.motions[h.motion].id, out->add_hands());
  }
  for (const Collider& c : take.colliders) {
    pb::ColliderSpec* pc = out->add_colliders();
    pc->set_name(c.name);
    pc->set_class_name(c.class_name);
    MeshToProto(c.geometry->mesh(), pc->mutable_mesh());
    pb::PoseSource* ps = pc->mutable_pose();
    switch (c.pose.kind) {
      case ColliderPoseSource::Kind::kStatic:
        TransformToProto(c.pose.offset, ps->mutable_static_pose());
        break;
      case ColliderPoseSource::Kind::kJoint:
        ps->mutable_joint()->set_motion(take.motions[c.pose.motion].id);
        ps->mutable_joint()->set_joint(c.pose.joint_name);
        TransformToProto(c.pose.offset, ps->mutable_joint()->mutable_offset());
        break;
      case ColliderPoseSource::Kind::kTrack:
        MotionToProto(*c.pose.track, c.name + ".track", ps->mutable_track()->mutable_motion());
        TransformToProto(c.pose.offset, ps->mutable_track()->mutable_offset());
        break;
    }
  }
}

absl::StatusOr<Side> SideFromProto(const std::string& side, const std::string& field) {
  auto s = ParseSide(side);
  if (!s.ok()) return Invalid(field, "must be \"left\" or \"right\", got '" + side + "'");
  return *s;
}

absl::StatusOr<Take> TakeFromProto(const pb::Take& msg, const TakeFromProtoOptions& options) {
  const TakeLimits& limits = options.limits;
  Take take;
  take.name = msg.name().empty() ? std::string("take") : msg.name();
  take.source = "take";
  if (msg.motions_size() == 0) return Invalid("take.motions", "a take needs at least one motion");
  if (msg.motions_size() > limits.max_motions) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "take.motions: ", msg.motions_size(), " motions, above the limit of ", limits.max_motions));
  }
  auto find_motion = [&](const std::string& id) -> int {
    for (size_t i = 0; i < take.motions.size(); ++i) {
      if (take.motions[i].id == id) return static_cast<int>(i);
    }
    return -1;
  };
  for (int i = 0; i < msg.motions_size(); ++i) {
    const std::string field = absl::StrCat("take.motions[", i, "]");
    const pb::Motion& pm = msg.motions(i);
    if (pm.id().empty()) return Invalid(field + ".id", "empty");
    if (find_motion(pm.id()) >= 0) return Invalid(field + ".id", "'" + pm.id() + "' used twice");
    FS_ASSIGN_OR_RETURN(Motion motion, MotionFromProto(pm, field, limits));
    TakeMotion tm;
    tm.id = pm.id();
    tm.path = field;
    tm.motion = std::make_shared<Motion>(std::move(motion));
    take.motions.push_back(std::move(tm));
  }
  for (int i = 0; i < msg.hands_size(); ++i) {
    const std::string field = absl::StrCat("take.hands[", i, "]");
    const pb::HandSpec& ph = msg.hands(i);
    TakeHand th;
    FS_ASSIGN_OR_RETURN(th.side, SideFromProto(ph.side(), field + ".side"));
    th.motion = find_motion(ph.motion());
    if (th.motion < 0) return Invalid(field + ".motion", "no motion with id '" + ph.motion() + "'");
    th.map.side = th.side;
    th.map.preset = "rpc";
    th.map.wrist = ph.wrist();
    const google::protobuf::RepeatedPtrField<std::string>* chains[kNumFingers] = {
        &ph.thumb(), &ph.index(), &ph.middle(), &ph.ring(), &ph.pinky()};
    for (int f = 0; f < kNumFingers; ++f) {
      th.map.fingers[f].assign(chains[f]->begin(), chains[f]->end());
    }
    if (ph.tips_size() != 0 && ph.tips_size() != kNumFingers) {
      return Invalid(field + ".tips", absl::StrCat("needs 0 or 5 entries, got ", ph.tips_size()));
    }
    for (int f = 0; f < ph.tips_size(); ++f) th.map.tips[f] = ph.tips(f);
    if (ph.has_mirrored()) th.map.mirrored = ph.mirrored();
    auto resolved = ResolveTakeHand(th.map, *take.motions[th.motion].motion);
    if (!resolved.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(field, ": ", resolved.status().message()));
    }
    th.resolved = *resolved;
    for (const TakeHand& other : take.hands) {
      if (other.side == th.side) return Invalid(field + ".side", "two hands with the same side");
    }
    take.hands.push_back(std::move(th));
  }
  if (msg.colliders_size() > limits.max_colliders) {
    return absl::ResourceExhaustedError(absl::StrCat("take.colliders: ", msg.colliders_size(),
                                                     " colliders, above the limit of ",
                                                     limits.max_colliders));
  }
  std::set<std::string> collider_names;
  for (int i = 0; i < msg.colliders_size(); ++i) {
    const std::string field = absl::StrCat("take.colliders[", i, "]");
    const pb::ColliderSpec& pc = msg.colliders(i);
    Collider col;
    col.class_name = pc.class_name();
    if (col.class_name.empty()) return Invalid(field + ".class_name", "empty");
    col.name = pc.name().empty() ? col.class_name : pc.name();
    if (!collider_names.insert(col.name).second)
      return Invalid(field + ".name", "'" + col.name + "' used twice");
    if (pc.has_mesh()) {
      FS_ASSIGN_OR_RETURN(TriangleMesh mesh, MeshFromProto(pc.mesh(), field + ".mesh", limits));
      // As the mesh files are loaded (core/mesh.h): faces of no area dropped (a client's loader
      // has dropped them already; a mesh built in memory, or a hostile one, may have them).
      // Closed meshes of zero-area needles made every inside test fall back to exact arithmetic
      // and the request take 340 times as long (found by fuzz/fuzz_request.cc).
      MeshLoadOptions load;
      load.max_vertices = limits.max_mesh_vertices;
      load.max_faces = limits.max_mesh_faces;
      FS_RETURN_IF_ERROR(FinalizeMesh(&mesh, load));
      auto geometry = options.build_mesh ? options.build_mesh(std::move(mesh))
                                         : MeshGeometry::Build(std::move(mesh), options.geometry);
      if (!geometry.ok()) {
        const absl::Status& s = geometry.status();
        return absl::Status(s.code(), absl::StrCat(field, ".mesh: ", s.message()));
      }
      col.geometry = *geometry;
      col.mesh_path = field + ".mesh";
    } else if (pc.geometry_case() == pb::ColliderSpec::kCatalogClass) {
      if (!options.catalog) {
        return absl::FailedPreconditionError(
            absl::StrCat(field, ".catalog_class: this server has no mesh catalog"));
      }
      auto geometry = options.catalog(pc.catalog_class());
      if (!geometry.ok()) {
        return absl::FailedPreconditionError(
            absl::StrCat(field, ".catalog_class: ", geometry.status().message()));
      }
      col.geometry = *geometry;
      col.mesh_path = "catalog:" + pc.catalog_class();
    } else {
      return Invalid(field, "needs a mesh or a catalog_class");
    }
    const pb::PoseSource& ps = pc.pose();
    const std::string pf = field + ".pose";
    switch (ps.source_case()) {
      case pb::PoseSource::kStaticPose: {
        col.pose.kind = ColliderPoseSource::Kind::kStatic;
        FS_ASSIGN_OR_RETURN(col.pose.offset,
                            TransformFromProto(ps.static_pose(), pf + ".static_pose"));
        break;
      }
      case pb::PoseSource::kJoint: {
        col.pose.kind = ColliderPoseSource::Kind::kJoint;
        col.pose.motion = find_motion(ps.joint().motion());
        if (col.pose.motion < 0)
          return Invalid(pf + ".joint.motion", "no motion with id '" + ps.joint().motion() + "'");
        col.pose.joint_name = ps.joint().joint();
        col.pose.joint = take.motions[col.pose.motion].motion->skeleton().Find(col.pose.joint_name);
        if (col.pose.joint < 0)
          return Invalid(pf + ".joint.joint", "no joint '" + col.pose.joint_name + "'");
        if (ps.joint().has_offset()) {
          FS_ASSIGN_OR_RETURN(col.pose.offset,
                              TransformFromProto(ps.joint().offset(), pf + ".joint.offset"));
        }
        break;
      }
      case pb::PoseSource::kTrack: {
        col.pose.kind = ColliderPoseSource::Kind::kTrack;
        FS_ASSIGN_OR_RETURN(Motion track,
                            MotionFromProto(ps.track().motion(), pf + ".track.motion", limits));
        col.pose.track = std::make_shared<const Motion>(std::move(track));
        col.pose.track_path = pf + ".track";
        if (ps.track().has_offset()) {
          FS_ASSIGN_OR_RETURN(col.pose.offset,
                              TransformFromProto(ps.track().offset(), pf + ".track.offset"));
        }
        break;
      }
      default:
        return Invalid(pf, "needs static_pose, joint or track");
    }
    take.colliders.push_back(std::move(col));
  }
  const absl::Status valid = take.Validate();
  if (!valid.ok()) return absl::InvalidArgumentError(valid.message());
  return take;
}

void TrajectoryToProto(const WristTrajectory& t, pb::WristTrajectory* out) {
  out->Clear();
  for (int i = 0; i < t.size(); ++i) {
    for (int k = 0; k < 3; ++k) out->add_positions(t.positions[i][k]);
    const Quat& q = t.rotations[i];
    out->add_rotations(q.w());
    out->add_rotations(q.x());
    out->add_rotations(q.y());
    out->add_rotations(q.z());
  }
}

absl::StatusOr<WristTrajectory> TrajectoryFromProto(const pb::WristTrajectory& t,
                                                    const std::string& field, int max_frames) {
  if (t.positions_size() % 3 != 0) return Invalid(field + ".positions", "needs 3 values per frame");
  const int n = t.positions_size() / 3;
  if (n == 0) return Invalid(field, "a trajectory needs at least one frame");
  if (n > max_frames) {
    return absl::ResourceExhaustedError(
        absl::StrCat(field, ": ", n, " frames, above the limit of ", max_frames));
  }
  if (t.rotations_size() != 4 * n) {
    return Invalid(field + ".rotations", absl::StrCat("needs 4 values per frame (", 4 * n,
                                                      "), got ", t.rotations_size()));
  }
  WristTrajectory out;
  out.positions.resize(n);
  out.rotations.resize(n);
  for (int i = 0; i < n; ++i) {
    out.positions[i] = Vec3(t.positions(3 * i), t.positions(3 * i + 1), t.positions(3 * i + 2));
    if (!out.positions[i].allFinite())
      return Invalid(field + ".positions", absl::StrCat("frame ", i, " is not finite"));
    const Quat q(t.rotations(4 * i), t.rotations(4 * i + 1), t.rotations(4 * i + 2),
                 t.rotations(4 * i + 3));
    const double norm = q.norm();
    if (!std::isfinite(norm))
      return Invalid(field + ".rotations", absl::StrCat("frame ", i, " is not finite"));
    if (norm < 1e-6)
      return Invalid(field + ".rotations", absl::StrCat("frame ", i, " is a zero-norm quaternion"));
    out.rotations[i] = q.normalized();
  }
  return out;
}

void SynthesisOptionsToProto(const synth::SynthesisOptions& options,
                             const synth::SynthesisOptions* base, pb::SynthesisOptions* out) {
  const google::protobuf::Descriptor* d = out->GetDescriptor();
  const google::protobuf::Reflection* r = out->GetReflection();
  for (const synth::OptionSpec& s : synth::OptionTable()) {
    const google::protobuf::FieldDescriptor* f = d->FindFieldByName(s.name);
    if (f == nullptr) continue;  // a test keeps this from happening
    if (base != nullptr && s.Json(options) == s.Json(*base)) continue;
    auto& o = const_cast<synth::SynthesisOptions&>(options);  // field() only takes the address
    switch (s.type) {
      case synth::OptionType::kInt:
        r->SetInt32(out, f, *s.Int(o));
        break;
      case synth::OptionType::kDouble:
        r->SetDouble(out, f, *s.Double(o));
        break;
      case synth::OptionType::kBool:
        r->SetBool(out, f, *s.Bool(o));
        break;
      case synth::OptionType::kString:
        r->SetString(out, f, *s.String(o));
        break;
    }
  }
}

absl::Status SynthesisOptionsFromProto(const pb::SynthesisOptions& msg,
                                       synth::SynthesisOptions* options) {
  const google::protobuf::Descriptor* d = msg.GetDescriptor();
  const google::protobuf::Reflection* r = msg.GetReflection();
  for (const synth::OptionSpec& s : synth::OptionTable()) {
    const google::protobuf::FieldDescriptor* f = d->FindFieldByName(s.name);
    if (f == nullptr || !r->HasField(msg, f)) continue;
    switch (s.type) {
      case synth::OptionType::kInt:
        *s.Int(*options) = r->GetInt32(msg, f);
        break;
      case synth::OptionType::kDouble:
        *s.Double(*options) = r->GetDouble(msg, f);
        break;
      case synth::OptionType::kBool:
        *s.Bool(*options) = r->GetBool(msg, f);
        break;
      case synth::OptionType::kString:
        *s.String(*options) = r->GetString(msg, f);
        break;
    }
  }
  return WithContext(options->Validate(), "options");
}

}  // namespace fingersynth::proto
