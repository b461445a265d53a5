// glTF 2.0 writing and reading (core/gltf.h). TinyGLTF (Debian's libtinygltf, a shared library) is
// used only here.
#include "core/gltf.h"

#include <tiny_gltf.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "core/file_io.h"
#include "core/json_util.h"
#include "core/take.h"

namespace fingersynth {
namespace {

namespace tg = tinygltf;

// ---------------------------------------------------------------------------------------------
// Writing

// One binary buffer, grown accessor by accessor (4-byte aligned views).
class BufferBuilder {
 public:
  explicit BufferBuilder(tg::Model* model) : model_(model) { model_->buffers.emplace_back(); }
  // A float accessor of `count` elements of `type` (TINYGLTF_TYPE_*) from `values`.
  int Floats(const std::vector<float>& values, int type, int count, bool min_max = false,
             int target = 0) {
    const int view = View(values.data(), values.size() * sizeof(float), target);
    tg::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    a.type = type;
    a.count = static_cast<size_t>(count);
    if (min_max && count > 0) {
      const int n = static_cast<int>(values.size()) / count;
      a.minValues.assign(n, INFINITY);
      a.maxValues.assign(n, -INFINITY);
      for (int i = 0; i < count; ++i) {
        for (int k = 0; k < n; ++k) {
          a.minValues[k] = std::min<double>(a.minValues[k], values[i * n + k]);
          a.maxValues[k] = std::max<double>(a.maxValues[k], values[i * n + k]);
        }
      }
    }
    model_->accessors.push_back(std::move(a));
    return static_cast<int>(model_->accessors.size()) - 1;
  }
  int Indices(const std::vector<std::uint32_t>& values) {
    const int view = View(values.data(), values.size() * sizeof(std::uint32_t),
                          TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    tg::Accessor a;
    a.bufferView = view;
    a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    a.type = TINYGLTF_TYPE_SCALAR;
    a.count = values.size();
    model_->accessors.push_back(std::move(a));
    return static_cast<int>(model_->accessors.size()) - 1;
  }

 private:
  int View(const void* data, size_t bytes, int target) {
    std::vector<unsigned char>& buf = model_->buffers[0].data;
    while (buf.size() % 4 != 0) buf.push_back(0);
    tg::BufferView v;
    v.buffer = 0;
    v.byteOffset = buf.size();
    v.byteLength = bytes;
    v.target = target;
    const auto* p = static_cast<const unsigned char*>(data);
    buf.insert(buf.end(), p, p + bytes);
    model_->bufferViews.push_back(std::move(v));
    return static_cast<int>(model_->bufferViews.size()) - 1;
  }
  tg::Model* model_;
};

std::string ChannelLayout(const Joint& j) {
  std::string s;
  for (ChannelType c : j.channels) absl::StrAppend(&s, s.empty() ? "" : " ", ChannelName(c));
  return s;
}

std::vector<double> ToVector(const Vec3& v) { return {v.x(), v.y(), v.z()}; }
std::vector<double> ToVector(const Quat& q) { return {q.x(), q.y(), q.z(), q.w()}; }

bool Finite(const Iso3& t) { return t.matrix().allFinite(); }

}  // namespace

GltfClip GltfClipOfTake(const Take& take, std::span<const Motion* const> motions) {
  GltfClip clip;
  clip.name = take.name;
  for (size_t m = 0; m < take.motions.size(); ++m) {
    const Motion* motion =
        m < motions.size() && motions[m] != nullptr ? motions[m] : take.motions[m].motion.get();
    clip.motions.push_back({take.motions[m].id, motion});
  }
  const int frames = take.num_frames();
  for (size_t c = 0; c < take.colliders.size(); ++c) {
    const Collider& col = take.colliders[c];
    GltfClip::Object o;
    o.name = col.name;
    o.class_name = col.class_name;
    o.mesh = &col.geometry->mesh();
    const bool moves = col.pose.kind != ColliderPoseSource::Kind::kStatic;
    for (int f = 0; f < (moves ? frames : std::min(frames, 1)); ++f) {
      o.poses.push_back(take.ColliderPose(static_cast<int>(c), f));
    }
    clip.objects.push_back(std::move(o));
  }
  return clip;
}

absl::StatusOr<std::string> FormatGlb(const GltfClip& clip) {
  if (clip.motions.empty()) return absl::InvalidArgumentError("glTF: a clip needs a motion");
  const Motion& first = *clip.motions.front().motion;
  const int frames = first.num_frames();
  const double dt = first.frame_time();
  if (frames < 1 || !(dt > 0) || !std::isfinite(dt))
    return absl::InvalidArgumentError("glTF: a clip needs frames and a positive frame time");
  for (const GltfClip::NamedMotion& m : clip.motions) {
    if (m.motion->num_frames() != frames || m.motion->frame_time() != dt) {
      return absl::InvalidArgumentError(
          absl::StrCat("glTF: motion \"", m.id, "\" has ", m.motion->num_frames(), " frames at ",
                       m.motion->frame_time(), " s, the clip ", frames, " at ", dt));
    }
    if (!m.motion->channels().allFinite())
      return absl::InvalidArgumentError(absl::StrCat("glTF: motion \"", m.id, "\": NaN values"));
  }
  tg::Model model;
  model.asset.generator = "fingersynth";
  BufferBuilder buffer(&model);
  tg::Scene scene;
  scene.name = clip.name;
  tg::Animation anim;
  anim.name = clip.name;
  std::vector<float> times(frames);
  for (int f = 0; f < frames; ++f) times[f] = static_cast<float>(f * dt);
  const int time_accessor =
      frames > 1 ? buffer.Floats(times, TINYGLTF_TYPE_SCALAR, frames, true) : -1;
  auto animate = [&](int node, const char* path, std::vector<float> values, int type) {
    if (time_accessor < 0) return;
    tg::AnimationSampler s;
    s.input = time_accessor;
    s.output = buffer.Floats(values, type, frames);
    s.interpolation = "LINEAR";
    anim.samplers.push_back(s);
    tg::AnimationChannel c;
    c.sampler = static_cast<int>(anim.samplers.size()) - 1;
    c.target_node = node;
    c.target_path = path;
    anim.channels.push_back(c);
  };

  for (const GltfClip::NamedMotion& nm : clip.motions) {
    const Motion& motion = *nm.motion;
    const Skeleton& sk = motion.skeleton();
    tg::Node group;
    group.name = nm.id;
    group.extras =
        tg::Value(tg::Value::Object{{"fingersynth_motion", tg::Value(nm.id)},
                                    {"unit_scale", tg::Value(motion.source_unit_scale())},
                                    {"frame_time", tg::Value(dt)}});
    const int group_index = static_cast<int>(model.nodes.size());
    model.nodes.push_back(group);
    scene.nodes.push_back(group_index);
    std::vector<int> node_of(sk.num_joints(), -1);
    for (int j = 0; j < sk.num_joints(); ++j) {
      const Joint& joint = sk.joint(j);
      tg::Node n;
      n.name = joint.name;
      n.translation = ToVector(joint.offset);
      if (!joint.RotationAxes().empty()) n.rotation = ToVector(motion.LocalRotation(0, j));
      n.extras = tg::Value(tg::Value::Object{{"bvh_channels", tg::Value(ChannelLayout(joint))}});
      const int index = static_cast<int>(model.nodes.size());
      node_of[j] = index;
      model.nodes.push_back(std::move(n));
      const int parent = joint.parent >= 0 ? node_of[joint.parent] : group_index;
      model.nodes[parent].children.push_back(index);
      if (joint.end_site) {
        tg::Node end;
        end.name = absl::StrCat(joint.name, "_end");
        end.translation = ToVector(*joint.end_site);
        end.extras = tg::Value(tg::Value::Object{{"bvh_end_site", tg::Value(true)}});
        model.nodes.push_back(std::move(end));
        model.nodes[index].children.push_back(static_cast<int>(model.nodes.size()) - 1);
      }
      bool has_position = false;
      for (ChannelType c : joint.channels) has_position = has_position || !IsRotation(c);
      if (!joint.RotationAxes().empty()) {
        std::vector<float> q(4 * static_cast<size_t>(frames));
        Quat prev = Quat::Identity();
        for (int f = 0; f < frames; ++f) {
          Quat r = motion.LocalRotation(f, j);
          if (f > 0 && r.coeffs().dot(prev.coeffs()) < 0) r.coeffs() = -r.coeffs();  // continuity
          prev = r;
          q[4 * f] = static_cast<float>(r.x());
          q[4 * f + 1] = static_cast<float>(r.y());
          q[4 * f + 2] = static_cast<float>(r.z());
          q[4 * f + 3] = static_cast<float>(r.w());
        }
        animate(index, "rotation", std::move(q), TINYGLTF_TYPE_VEC4);
      }
      if (has_position) {
        std::vector<float> t(3 * static_cast<size_t>(frames));
        for (int f = 0; f < frames; ++f) {
          const Vec3 v = motion.LocalTranslation(f, j);
          for (int k = 0; k < 3; ++k) t[3 * f + k] = static_cast<float>(v[k]);
        }
        animate(index, "translation", std::move(t), TINYGLTF_TYPE_VEC3);
      }
    }
  }

  for (const GltfClip::Object& o : clip.objects) {
    if (o.mesh == nullptr || o.mesh->faces.empty())
      return absl::InvalidArgumentError(absl::StrCat("glTF: object \"", o.name, "\" has no mesh"));
    if (o.poses.size() != 1 && o.poses.size() != static_cast<size_t>(frames)) {
      return absl::InvalidArgumentError(absl::StrCat("glTF: object \"", o.name, "\" has ",
                                                     o.poses.size(), " poses for ", frames,
                                                     " frames (1 or one per frame)"));
    }
    for (const Iso3& p : o.poses) {
      if (!Finite(p))
        return absl::InvalidArgumentError(absl::StrCat("glTF: object \"", o.name, "\": NaN pose"));
    }
    std::vector<float> positions;
    positions.reserve(3 * o.mesh->vertices.size());
    for (const Vec3& v : o.mesh->vertices) {
      if (!v.allFinite())
        return absl::InvalidArgumentError(
            absl::StrCat("glTF: object \"", o.name, "\": NaN vertex"));
      for (int k = 0; k < 3; ++k) positions.push_back(static_cast<float>(v[k]));
    }
    std::vector<std::uint32_t> indices;
    indices.reserve(3 * o.mesh->faces.size());
    for (const Eigen::Vector3i& f : o.mesh->faces) {
      for (int k = 0; k < 3; ++k) indices.push_back(static_cast<std::uint32_t>(f[k]));
    }
    tg::Material material;
    material.name = o.class_name.empty() ? o.name : o.class_name;
    material.pbrMetallicRoughness.baseColorFactor = {o.color[0], o.color[1], o.color[2],
                                                     o.color[3]};
    material.pbrMetallicRoughness.metallicFactor = 0.0;
    material.pbrMetallicRoughness.roughnessFactor = 0.7;
    material.doubleSided = true;  // open meshes (cups) are seen from inside too
    model.materials.push_back(std::move(material));
    tg::Primitive prim;
    prim.attributes["POSITION"] =
        buffer.Floats(positions, TINYGLTF_TYPE_VEC3, static_cast<int>(o.mesh->vertices.size()),
                      true, TINYGLTF_TARGET_ARRAY_BUFFER);
    prim.indices = buffer.Indices(indices);
    prim.material = static_cast<int>(model.materials.size()) - 1;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    tg::Mesh mesh;
    mesh.name = o.name;
    mesh.primitives.push_back(std::move(prim));
    model.meshes.push_back(std::move(mesh));
    tg::Node n;
    n.name = o.name;
    n.mesh = static_cast<int>(model.meshes.size()) - 1;
    const Iso3& p0 = o.poses.front();
    n.translation = ToVector(Vec3(p0.translation()));
    n.rotation = ToVector(Quat(p0.rotation()).normalized());
    n.extras = tg::Value(tg::Value::Object{{"class", tg::Value(o.class_name)}});
    const int index = static_cast<int>(model.nodes.size());
    model.nodes.push_back(std::move(n));
    scene.nodes.push_back(index);
    if (o.poses.size() > 1) {
      std::vector<float> t(3 * static_cast<size_t>(frames)), q(4 * static_cast<size_t>(frames));
      Quat prev = Quat::Identity();
      for (int f = 0; f < frames; ++f) {
        const Vec3 v = o.poses[f].translation();
        Quat r = Quat(o.poses[f].rotation()).normalized();
        if (f > 0 && r.coeffs().dot(prev.coeffs()) < 0) r.coeffs() = -r.coeffs();
        prev = r;
        for (int k = 0; k < 3; ++k) t[3 * f + k] = static_cast<float>(v[k]);
        q[4 * f] = static_cast<float>(r.x());
        q[4 * f + 1] = static_cast<float>(r.y());
        q[4 * f + 2] = static_cast<float>(r.z());
        q[4 * f + 3] = static_cast<float>(r.w());
      }
      animate(index, "translation", std::move(t), TINYGLTF_TYPE_VEC3);
      animate(index, "rotation", std::move(q), TINYGLTF_TYPE_VEC4);
    }
  }
  model.scenes.push_back(std::move(scene));
  model.defaultScene = 0;
  if (!anim.channels.empty()) model.animations.push_back(std::move(anim));

  tg::TinyGLTF writer;
  std::ostringstream out;
  if (!writer.WriteGltfSceneToStream(&model, out, /*prettyPrint=*/false, /*writeBinary=*/true))
    return absl::InternalError("glTF: writing the GLB failed");
  return out.str();
}

absl::Status WriteGlb(const GltfClip& clip, const std::string& path) {
  absl::StatusOr<std::string> bytes = FormatGlb(clip);
  if (!bytes.ok()) return WithContext(bytes.status(), path);
  return WriteFileAtomically(path, *bytes);
}

// ---------------------------------------------------------------------------------------------
// Reading

namespace {

// Values of an accessor as floats (count × components), normalized integers converted (glTF 2.0
// §3.11); sparse accessors are refused.
absl::StatusOr<std::vector<float>> ReadFloats(const tg::Model& model, int index,
                                              const std::string& what) {
  if (index < 0 || index >= static_cast<int>(model.accessors.size()))
    return absl::InvalidArgumentError(absl::StrCat(what, ": accessor ", index, " does not exist"));
  const tg::Accessor& a = model.accessors[index];
  const std::string name = absl::StrCat(what, ": accessor ", index);
  if (a.sparse.isSparse)
    return absl::InvalidArgumentError(absl::StrCat(name, ": sparse accessors are not supported"));
  if (a.bufferView < 0 || a.bufferView >= static_cast<int>(model.bufferViews.size()))
    return absl::InvalidArgumentError(absl::StrCat(name, ": no buffer view"));
  const tg::BufferView& v = model.bufferViews[a.bufferView];
  if (v.buffer < 0 || v.buffer >= static_cast<int>(model.buffers.size()))
    return absl::InvalidArgumentError(absl::StrCat(name, ": no buffer"));
  const std::vector<unsigned char>& data = model.buffers[v.buffer].data;
  const int components = tg::GetNumComponentsInType(static_cast<uint32_t>(a.type));
  const int size = tg::GetComponentSizeInBytes(static_cast<uint32_t>(a.componentType));
  if (components <= 0 || size <= 0)
    return absl::InvalidArgumentError(absl::StrCat(name, ": unknown type"));
  const int stride = a.ByteStride(v);
  if (stride <= 0) return absl::InvalidArgumentError(absl::StrCat(name, ": bad byte stride"));
  // Offsets and counts come from the file: compared without sums or products that could wrap.
  const size_t element = static_cast<size_t>(components) * size;
  if (v.byteOffset > data.size() || v.byteLength > data.size() - v.byteOffset ||
      a.byteOffset > v.byteLength)
    return absl::InvalidArgumentError(absl::StrCat(name, ": runs past its buffer"));
  const size_t start = v.byteOffset + a.byteOffset;
  const size_t room = v.byteLength - a.byteOffset;  // bytes of the view from the accessor's start
  if (a.count > 0 && (room < element || (a.count - 1) > (room - element) / stride))
    return absl::InvalidArgumentError(absl::StrCat(name, ": runs past its buffer"));
  std::vector<float> out(a.count * components);
  for (size_t i = 0; i < a.count; ++i) {
    const unsigned char* p = data.data() + start + i * stride;
    for (int k = 0; k < components; ++k) {
      const unsigned char* c = p + k * size;
      double x = 0;
      switch (a.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
          float f;
          std::memcpy(&f, c, 4);
          x = f;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_BYTE: {
          const auto b = static_cast<std::int8_t>(*c);
          x = a.normalized ? std::max(b / 127.0, -1.0) : b;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          x = a.normalized ? *c / 255.0 : *c;
          break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          std::int16_t s;
          std::memcpy(&s, c, 2);
          x = a.normalized ? std::max(s / 32767.0, -1.0) : s;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
          std::uint16_t s;
          std::memcpy(&s, c, 2);
          x = a.normalized ? s / 65535.0 : s;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
          std::uint32_t s;
          std::memcpy(&s, c, 4);
          x = s;
          break;
        }
        default:
          return absl::InvalidArgumentError(
              absl::StrCat(name, ": component type ", a.componentType, " is not supported"));
      }
      if (!std::isfinite(x)) return absl::InvalidArgumentError(absl::StrCat(name, ": NaN value"));
      out[i * components + k] = static_cast<float>(x);
    }
  }
  return out;
}

// One animated property of a node: key times and values (components each; CUBICSPLINE keeps
// in-tangent, value, out-tangent triples).
struct Track {
  std::vector<float> times, values;
  int components = 0;
  enum class Interp { kLinear, kStep, kCubic } interp = Interp::kLinear;

  // The value at time t (components doubles into out).
  void Sample(double t, bool rotation, double* out) const {
    const size_t n = times.size();
    const int c = components;
    const int stride = interp == Interp::kCubic ? 3 * c : c;
    const int at = interp == Interp::kCubic ? c : 0;  // the value within a cubic triple
    auto value = [&](size_t k, int i) { return static_cast<double>(values[k * stride + at + i]); };
    if (n == 1 || t <= times[0]) {
      for (int i = 0; i < c; ++i) out[i] = value(0, i);
      return;
    }
    if (t >= times[n - 1]) {
      for (int i = 0; i < c; ++i) out[i] = value(n - 1, i);
      return;
    }
    const size_t k1 =
        static_cast<size_t>(std::upper_bound(times.begin(), times.end(), t) - times.begin());
    const size_t k0 = k1 - 1;
    const double t0 = times[k0], t1 = times[k1], dt = t1 - t0;
    const double u = dt > 0 ? (t - t0) / dt : 0;
    if (interp == Interp::kStep) {
      for (int i = 0; i < c; ++i) out[i] = value(k0, i);
      return;
    }
    if (interp == Interp::kCubic) {
      const double u2 = u * u, u3 = u2 * u;
      const double h00 = 2 * u3 - 3 * u2 + 1, h10 = u3 - 2 * u2 + u, h01 = -2 * u3 + 3 * u2,
                   h11 = u3 - u2;
      for (int i = 0; i < c; ++i) {
        const double out_tangent = values[k0 * stride + 2 * c + i];
        const double in_tangent = values[k1 * stride + i];
        out[i] = h00 * value(k0, i) + h10 * dt * out_tangent + h01 * value(k1, i) +
                 h11 * dt * in_tangent;
      }
      if (rotation) {
        const double norm =
            std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
        if (norm > 0)
          for (int i = 0; i < 4; ++i) out[i] /= norm;
      }
      return;
    }
    if (rotation) {
      const Quat a(value(k0, 3), value(k0, 0), value(k0, 1), value(k0, 2));
      const Quat b(value(k1, 3), value(k1, 0), value(k1, 1), value(k1, 2));
      const Quat q = a.normalized().slerp(u, b.normalized());
      out[0] = q.x();
      out[1] = q.y();
      out[2] = q.z();
      out[3] = q.w();
      return;
    }
    for (int i = 0; i < c; ++i) out[i] = (1 - u) * value(k0, i) + u * value(k1, i);
  }
};

// The time of frame f as float32 key times hold it: a file written at this frame time has its key
// exactly there (no blend with the next key from rounding).
double KeyTime(double start, int f, double dt) { return static_cast<float>(start + f * dt); }

const tg::Value* Extra(const tg::Node& n, const char* key) {
  if (!n.extras.IsObject() || !n.extras.Has(key)) return nullptr;
  return &n.extras.Get(key);
}

absl::StatusOr<std::vector<ChannelType>> ParseLayout(const std::string& text,
                                                     const std::string& where) {
  static const std::map<std::string, ChannelType, std::less<>> kNames = {
      {"Xposition", ChannelType::kXposition}, {"Yposition", ChannelType::kYposition},
      {"Zposition", ChannelType::kZposition}, {"Xrotation", ChannelType::kXrotation},
      {"Yrotation", ChannelType::kYrotation}, {"Zrotation", ChannelType::kZrotation}};
  std::vector<ChannelType> out;
  for (absl::string_view word : absl::StrSplit(text, ' ', absl::SkipEmpty())) {
    auto it = kNames.find(std::string(word));
    if (it == kNames.end())
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": bvh_channels: unknown channel \"", std::string(word), "\""));
    out.push_back(it->second);
  }
  return out;
}

}  // namespace

absl::StatusOr<std::vector<GltfMotion>> ParseGltf(std::string_view bytes, const std::string& name,
                                                  const std::string& base_dir,
                                                  const GltfReadOptions& options) {
  if (!(options.frame_time >= 0) || !std::isfinite(options.frame_time) || options.max_frames < 1)
    return absl::InvalidArgumentError(absl::StrCat(name, ": invalid glTF read options"));
  tg::Model model;
  tg::TinyGLTF loader;
  // Images are never needed: refuse to decode them (no stb_image in the path of untrusted bytes).
  loader.SetImageLoader([](tg::Image*, const int, std::string*, std::string*, int, int,
                           const unsigned char*, int, void*) { return true; },
                        nullptr);
  std::string err, warn;
  const bool binary = bytes.size() >= 4 && bytes.substr(0, 4) == "glTF";
  // tinygltf's JSON parser recurses once per level of nesting: the depth check of our own reader
  // first (a 100 000-deep file overflowed the stack). In a GLB: its length (header bytes 8-11)
  // must be the file's, and the JSON chunk (length at 12, data from 20) is what is checked.
  std::string_view json_text = bytes;
  if (binary && bytes.size() >= 20) {
    auto u32 = [&](size_t at) {
      uint32_t v;
      std::memcpy(&v, bytes.data() + at, 4);
      return v;  // GLB is little-endian, as every machine we build for
    };
    if (u32(8) != bytes.size()) {
      return absl::InvalidArgumentError(absl::StrCat(name, ": the GLB header says ", u32(8),
                                                     " bytes, the file has ", bytes.size()));
    }
    json_text = bytes.substr(20, std::min<size_t>(u32(12), bytes.size() - 20));
  }
  FS_RETURN_IF_ERROR(CheckJsonDepth(json_text, name));
  bool ok = false;
  if (binary) {
    ok = loader.LoadBinaryFromMemory(&model, &err, &warn,
                                     reinterpret_cast<const unsigned char*>(bytes.data()),
                                     static_cast<unsigned int>(bytes.size()), base_dir);
  } else {
    ok = loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(),
                                    static_cast<unsigned int>(bytes.size()), base_dir);
  }
  if (!ok) {
    std::string msg = err.empty() ? warn : err;
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    return absl::InvalidArgumentError(absl::StrCat(name, ": not a readable glTF file: ", msg));
  }
  const int num_nodes = static_cast<int>(model.nodes.size());
  std::vector<int> parent(num_nodes, -1);
  for (int i = 0; i < num_nodes; ++i) {
    for (int c : model.nodes[i].children) {
      if (c < 0 || c >= num_nodes || parent[c] != -1 || c == i)
        return absl::InvalidArgumentError(absl::StrCat(
            name, ": node ", i, " (\"", model.nodes[i].name, "\"): children do not form a tree"));
      parent[c] = i;
    }
  }
  // Cycles: every node must reach a root within num_nodes steps.
  for (int i = 0; i < num_nodes; ++i) {
    int k = i, steps = 0;
    while (k >= 0 && steps <= num_nodes) k = parent[k], ++steps;
    if (k >= 0)
      return absl::InvalidArgumentError(absl::StrCat(name, ": node hierarchy has a cycle"));
  }
  auto node_name = [&](int i) {
    return absl::StrCat(name, ": node ", i, " (\"", model.nodes[i].name, "\")");
  };

  // The motions' top nodes: groups (their children are roots), or skin roots / mesh-free roots.
  struct Group {
    std::string id;
    std::vector<int> roots;
    double frame_time = 0, unit_scale = 1;
  };
  std::vector<Group> groups;
  for (int i = 0; i < num_nodes; ++i) {
    if (const tg::Value* id = Extra(model.nodes[i], "fingersynth_motion"); id && id->IsString()) {
      Group g;
      g.id = id->Get<std::string>();
      g.roots = model.nodes[i].children;
      if (const tg::Value* ft = Extra(model.nodes[i], "frame_time"); ft && ft->IsNumber())
        g.frame_time = ft->GetNumberAsDouble();
      if (const tg::Value* us = Extra(model.nodes[i], "unit_scale"); us && us->IsNumber())
        g.unit_scale = us->GetNumberAsDouble();
      groups.push_back(std::move(g));
    }
  }
  auto subtree_has_mesh = [&](int root) {
    std::vector<int> stack = {root};
    while (!stack.empty()) {
      const int k = stack.back();
      stack.pop_back();
      if (model.nodes[k].mesh >= 0) return true;
      for (int c : model.nodes[k].children) stack.push_back(c);
    }
    return false;
  };
  if (groups.empty()) {
    for (const tg::Skin& skin : model.skins) {
      // The skin's root: its skeleton node, else the joint whose parent is not a joint.
      int root = skin.skeleton;
      if (root < 0 || root >= num_nodes) {
        for (int j : skin.joints) {
          if (j < 0 || j >= num_nodes) continue;
          if (parent[j] < 0 ||
              std::find(skin.joints.begin(), skin.joints.end(), parent[j]) == skin.joints.end()) {
            root = j;
            break;
          }
        }
      }
      if (root >= 0)
        groups.push_back({skin.name.empty() ? model.nodes[root].name : skin.name, {root}});
    }
  }
  if (groups.empty()) {
    std::vector<int> roots;
    if (!model.scenes.empty()) {
      const int s =
          model.defaultScene >= 0 && model.defaultScene < static_cast<int>(model.scenes.size())
              ? model.defaultScene
              : 0;
      roots = model.scenes[s].nodes;
    } else {
      for (int i = 0; i < num_nodes; ++i)
        if (parent[i] < 0) roots.push_back(i);
    }
    for (int r : roots) {
      if (r < 0 || r >= num_nodes)
        return absl::InvalidArgumentError(
            absl::StrCat(name, ": scene node ", r, " does not exist"));
      if (!subtree_has_mesh(r)) groups.push_back({model.nodes[r].name, {r}});
    }
  }
  if (groups.empty())
    return absl::InvalidArgumentError(absl::StrCat(name,
                                                   ": no skeleton (a node tree without "
                                                   "meshes, a skin or fingersynth motion)"));

  // Tracks per node from the first animation (the take's; others are ignored).
  std::map<std::pair<int, std::string>, Track> tracks;
  // The clip runs from the earliest key (0 in our files; Blender's start at the scene's first
  // frame, 1 / fps) to the latest.
  double min_step = INFINITY, start = INFINITY, end = 0;
  if (!model.animations.empty()) {
    const tg::Animation& anim = model.animations.front();
    const std::string what = absl::StrCat(name, ": animation \"", anim.name, "\"");
    for (const tg::AnimationChannel& ch : anim.channels) {
      if (ch.target_node < 0 || ch.target_node >= num_nodes) continue;
      if (ch.target_path != "rotation" && ch.target_path != "translation") {
        if (ch.target_path == "scale") {
          // Exporters key constant scales too (Blender's samples every channel): a scale that
          // stays the node's static one is no animation; any other is refused.
          if (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size()))
            return absl::InvalidArgumentError(absl::StrCat(what, ": channel without sampler"));
          FS_ASSIGN_OR_RETURN(const std::vector<float> scales,
                              ReadFloats(model, anim.samplers[ch.sampler].output, what));
          const tg::Node& n = model.nodes[ch.target_node];
          for (size_t k = 0; k < scales.size(); ++k) {
            const double s0 = n.scale.size() == 3 ? n.scale[k % 3] : 1.0;
            if (std::abs(scales[k] - s0) > 1e-5 * std::max(1.0, std::abs(s0))) {
              return absl::InvalidArgumentError(
                  absl::StrCat(node_name(ch.target_node), ": animated scale is not supported (",
                               scales[k], " against the node's ", s0, ")"));
            }
          }
        }
        continue;  // constant scales, morph weights
      }
      if (ch.sampler < 0 || ch.sampler >= static_cast<int>(anim.samplers.size()))
        return absl::InvalidArgumentError(absl::StrCat(what, ": channel without sampler"));
      const tg::AnimationSampler& s = anim.samplers[ch.sampler];
      Track t;
      t.components = ch.target_path == "rotation" ? 4 : 3;
      t.interp = s.interpolation == "STEP"          ? Track::Interp::kStep
                 : s.interpolation == "CUBICSPLINE" ? Track::Interp::kCubic
                                                    : Track::Interp::kLinear;
      FS_ASSIGN_OR_RETURN(t.times, ReadFloats(model, s.input, what));
      FS_ASSIGN_OR_RETURN(t.values, ReadFloats(model, s.output, what));
      const size_t per_key = (t.interp == Track::Interp::kCubic ? 3 : 1) * t.components;
      if (t.times.empty() || t.values.size() != t.times.size() * per_key) {
        return absl::InvalidArgumentError(absl::StrCat(what, ": sampler ", ch.sampler, " has ",
                                                       t.times.size(), " key times and ",
                                                       t.values.size(), " values"));
      }
      for (size_t k = 1; k < t.times.size(); ++k) {
        const double step = t.times[k] - t.times[k - 1];
        if (!(step > 0))
          return absl::InvalidArgumentError(
              absl::StrCat(what, ": sampler ", ch.sampler, ": key times must increase"));
        min_step = std::min(min_step, step);
      }
      start = std::min<double>(start, t.times.front());
      end = std::max<double>(end, t.times.back());
      tracks[{ch.target_node, ch.target_path}] = std::move(t);
    }
  }

  std::vector<GltfMotion> out;
  for (const Group& g : groups) {
    double dt = g.frame_time > 0 ? g.frame_time : options.frame_time;
    if (!(dt > 0)) dt = std::isfinite(min_step) ? min_step : 1.0 / 30.0;
    if (!std::isfinite(start)) start = end = 0;  // no animation: one frame of the rest pose
    const double frames_d = std::floor((end - start) / dt + 0.5) + 1;
    if (frames_d > options.max_frames) {
      return absl::ResourceExhaustedError(absl::StrCat(name, ": \"", g.id, "\" would have ",
                                                       frames_d, " frames, more than ",
                                                       options.max_frames));
    }
    const int frames = static_cast<int>(frames_d);
    // Joints in depth-first order with the static uniform scale above each.
    std::vector<Joint> joints;
    std::vector<int> node_of;      // joint → node
    std::vector<double> scale_of;  // accumulated static scale of the joint's parent frame
    struct Item {
      int node, parent_joint;
      double scale;
    };
    std::vector<Item> stack;
    for (auto it = g.roots.rbegin(); it != g.roots.rend(); ++it) {
      if (*it < 0 || *it >= num_nodes)
        return absl::InvalidArgumentError(absl::StrCat(name, ": node ", *it, " does not exist"));
      stack.push_back({*it, -1, 1.0});
    }
    while (!stack.empty()) {
      const Item item = stack.back();
      stack.pop_back();
      const tg::Node& n = model.nodes[item.node];
      if (n.mesh >= 0) continue;  // a mesh under a skeleton is not a joint
      if (!n.matrix.empty())
        return absl::InvalidArgumentError(
            absl::StrCat(node_name(item.node), ": matrix transforms are not supported"));
      double s = 1;
      if (!n.scale.empty()) {
        if (n.scale.size() != 3 ||
            std::abs(n.scale[0] - n.scale[1]) > 1e-5 * std::abs(n.scale[0]) ||
            std::abs(n.scale[0] - n.scale[2]) > 1e-5 * std::abs(n.scale[0]) || !(n.scale[0] > 0)) {
          return absl::InvalidArgumentError(absl::StrCat(
              node_name(item.node), ": only uniform positive scales are supported (",
              n.scale.size() == 3 ? absl::StrCat(n.scale[0], " ", n.scale[1], " ", n.scale[2])
                                  : std::string("not 3 values"),
              "; within float32 rounding)"));
        }
        s = (n.scale[0] + n.scale[1] + n.scale[2]) / 3;
      }
      Vec3 t = Vec3::Zero();
      if (n.translation.size() == 3) t = Vec3(n.translation[0], n.translation[1], n.translation[2]);
      if (!t.allFinite())
        return absl::InvalidArgumentError(absl::StrCat(node_name(item.node), ": NaN translation"));
      if (const tg::Value* e = Extra(n, "bvh_end_site"); e && item.parent_joint >= 0) {
        joints[item.parent_joint].end_site = item.scale * t;
        continue;
      }
      Joint j;
      j.name = n.name.empty() ? absl::StrCat("node", item.node) : n.name;
      j.parent = item.parent_joint;
      j.offset = item.scale * t;
      const bool pos_animated = tracks.count({item.node, "translation"}) > 0;
      if (const tg::Value* layout = Extra(n, "bvh_channels"); layout && layout->IsString()) {
        FS_ASSIGN_OR_RETURN(j.channels,
                            ParseLayout(layout->Get<std::string>(), node_name(item.node)));
      } else {
        if (item.parent_joint < 0 || pos_animated)
          j.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition};
        j.channels.insert(j.channels.end(), {ChannelType::kZrotation, ChannelType::kYrotation,
                                             ChannelType::kXrotation});
      }
      const int index = static_cast<int>(joints.size());
      joints.push_back(std::move(j));
      node_of.push_back(item.node);
      scale_of.push_back(item.scale);
      const double child_scale = item.scale * s;
      for (auto it = n.children.rbegin(); it != n.children.rend(); ++it)
        stack.push_back({*it, index, child_scale});
    }
    if (joints.empty())
      return absl::InvalidArgumentError(absl::StrCat(name, ": \"", g.id, "\" has no joints"));
    Skeleton skeleton(std::move(joints));
    if (static_cast<double>(frames) * skeleton.num_channels() > options.max_channel_values) {
      return absl::ResourceExhaustedError(absl::StrCat(
          name, ": \"", g.id, "\" would have ", frames, " frames of ", skeleton.num_channels(),
          " channels, more than ", options.max_channel_values, " values"));
    }
    Motion::ChannelMatrix channels = Motion::ChannelMatrix::Zero(frames, skeleton.num_channels());
    Motion motion(skeleton, dt, std::move(channels));
    motion.set_source_unit_scale(g.unit_scale > 0 && std::isfinite(g.unit_scale) ? g.unit_scale
                                                                                 : 1.0);
    for (int j = 0; j < skeleton.num_joints(); ++j) {
      const tg::Node& n = model.nodes[node_of[j]];
      const Joint& joint = skeleton.joint(j);
      Quat rest = Quat::Identity();
      if (n.rotation.size() == 4)
        rest = Quat(n.rotation[3], n.rotation[0], n.rotation[1], n.rotation[2]).normalized();
      Vec3 rest_t = joint.offset / std::max(scale_of[j], 1e-300);
      auto rot = tracks.find({node_of[j], "rotation"});
      auto pos = tracks.find({node_of[j], "translation"});
      for (int f = 0; f < frames; ++f) {
        if (f > 0) {  // the previous frame's angles choose the Euler branch (continuity)
          for (size_t c = 0; c < joint.channels.size(); ++c)
            motion.mutable_channels()(f, joint.first_channel + c) =
                motion.channels()(f - 1, joint.first_channel + c);
        }
        Quat q = rest;
        if (rot != tracks.end()) {
          double v[4];
          rot->second.Sample(KeyTime(start, f, dt), true, v);
          q = Quat(v[3], v[0], v[1], v[2]);
          if (!(q.norm() > 0))
            return absl::InvalidArgumentError(
                absl::StrCat(node_name(node_of[j]), ": zero rotation"));
          q.normalize();
        }
        if (!joint.RotationAxes().empty()) motion.SetLocalRotation(f, j, q);
        Vec3 t = rest_t;
        if (pos != tracks.end()) {
          double v[3];
          pos->second.Sample(KeyTime(start, f, dt), false, v);
          t = Vec3(v[0], v[1], v[2]);
        }
        t *= scale_of[j];
        double* row = motion.mutable_channels().row(f).data() + joint.first_channel;
        for (size_t c = 0; c < joint.channels.size(); ++c) {
          if (!IsRotation(joint.channels[c])) row[c] = t[ChannelAxis(joint.channels[c])];
        }
      }
    }
    out.push_back({g.id, std::move(motion)});
  }
  return out;
}

absl::StatusOr<std::vector<GltfMotion>> ReadGltf(const std::string& path,
                                                 const GltfReadOptions& options) {
  FS_ASSIGN_OR_RETURN(std::string bytes, ReadTextFile(path, options.max_bytes));
  return ParseGltf(bytes, path, DirName(path), options);
}

}  // namespace fingersynth
