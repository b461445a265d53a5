// glTF round trips (core/gltf.h): every real BVH in ../shared/data and the demo take's motions
// through GLB and back within 0.01°, a hand-written glTF without our extras read by its documented
// defaults (analytic key values), and malformed files refused with the file's name.
#include "core/gltf.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "core/bvh.h"
#include "core/take.h"
#include "tests/test_data.h"

namespace fingersynth {
namespace {

namespace fs = std::filesystem;

double AngleDeg(const Quat& a, const Quat& b) { return a.angularDistance(b) / kDegToRad; }

// The glTF motion matches `m`: the same skeleton (names, parents, offsets, channels, End Sites),
// frames and time, and every local rotation within max_deg and translation within ~float32.
void ExpectSameMotion(const Motion& m, const Motion& back, double max_deg,
                      const std::string& what) {
  const Skeleton &a = m.skeleton(), &b = back.skeleton();
  ASSERT_EQ(a.num_joints(), b.num_joints()) << what;
  ASSERT_EQ(m.num_frames(), back.num_frames()) << what;
  EXPECT_DOUBLE_EQ(m.frame_time(), back.frame_time()) << what;
  EXPECT_EQ(m.source_unit_scale(), back.source_unit_scale()) << what;
  double extent = 1e-3;
  for (int j = 0; j < a.num_joints(); ++j) extent = std::max(extent, a.joint(j).offset.norm());
  for (int f = 0; f < m.num_frames(); ++f)
    for (int j = 0; j < a.num_joints(); ++j)
      extent = std::max(extent, m.LocalTranslation(f, j).norm());
  const double tol = 2e-7 * extent;  // float32 storage
  for (int j = 0; j < a.num_joints(); ++j) {
    const Joint &ja = a.joint(j), &jb = b.joint(j);
    ASSERT_EQ(ja.name, jb.name) << what;
    ASSERT_EQ(ja.parent, jb.parent) << what << " " << ja.name;
    ASSERT_EQ(ja.channels, jb.channels) << what << " " << ja.name;
    EXPECT_LE((ja.offset - jb.offset).norm(), tol) << what << " " << ja.name;
    ASSERT_EQ(ja.end_site.has_value(), jb.end_site.has_value()) << what << " " << ja.name;
    if (ja.end_site) {
      EXPECT_LE((*ja.end_site - *jb.end_site).norm(), tol) << what;
    }
  }
  double worst = 0, worst_t = 0;
  for (int f = 0; f < m.num_frames(); ++f) {
    for (int j = 0; j < a.num_joints(); ++j) {
      worst = std::max(worst, AngleDeg(m.LocalRotation(f, j), back.LocalRotation(f, j)));
      worst_t = std::max(worst_t, (m.LocalTranslation(f, j) - back.LocalTranslation(f, j)).norm());
    }
  }
  EXPECT_LE(worst, max_deg) << what;
  EXPECT_LE(worst_t, tol) << what;
}

TEST(GltfTest, EveryRealBvhRoundTripsWithinAHundredthOfADegree) {
  FS_REQUIRE_DATA("manipnet/cup1/leftHand.bvh");
  int files = 0;
  for (const fs::directory_entry& e : fs::recursive_directory_iterator(testing::DataDir())) {
    if (e.path().extension() != ".bvh") continue;
    absl::StatusOr<Motion> m = ReadBvh(e.path().string());
    ASSERT_TRUE(m.ok()) << m.status();
    GltfClip clip;
    clip.name = e.path().stem().string();
    clip.motions.push_back({"clip", &*m});
    absl::StatusOr<std::string> glb = FormatGlb(clip);
    ASSERT_TRUE(glb.ok()) << e.path() << ": " << glb.status();
    absl::StatusOr<std::vector<GltfMotion>> back = ParseGltf(*glb, e.path().string(), ".");
    ASSERT_TRUE(back.ok()) << back.status();
    ASSERT_EQ(back->size(), 1u);
    EXPECT_EQ((*back)[0].id, "clip");
    ExpectSameMotion(*m, (*back)[0].motion, 0.01, e.path().string());
    // And on to BVH text that parses to the same clip again.
    absl::StatusOr<Motion> again = ParseBvh(FormatBvh((*back)[0].motion), "again");
    ASSERT_TRUE(again.ok()) << again.status();
    ExpectSameMotion(*m, *again, 0.01, e.path().string() + " (as BVH)");
    ++files;
  }
  EXPECT_GE(files, 13);
}

TEST(GltfTest, ATakeWithItsCollidersRoundTripsItsMotions) {
  FS_REQUIRE_DATA("manipnet/cup1/leftHand.bvh");
  absl::StatusOr<Take> take = LoadTake(testing::SourcePath("examples/manipnet/cup1.take.json"));
  ASSERT_TRUE(take.ok()) << take.status();
  const GltfClip clip = GltfClipOfTake(*take);
  ASSERT_EQ(clip.objects.size(), take->colliders.size());
  ASSERT_EQ(clip.objects[0].poses.size(), static_cast<size_t>(take->num_frames()));
  absl::StatusOr<std::string> glb = FormatGlb(clip);
  ASSERT_TRUE(glb.ok()) << glb.status();
  absl::StatusOr<std::vector<GltfMotion>> back = ParseGltf(*glb, "cup1.glb", ".");
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), take->motions.size());  // the mesh nodes are not motions
  for (size_t m = 0; m < take->motions.size(); ++m) {
    EXPECT_EQ((*back)[m].id, take->motions[m].id);
    ExpectSameMotion(*take->motions[m].motion, (*back)[m].motion, 0.01, take->motions[m].id);
  }
}

// A glTF as another tool writes it: no extras, a uniform scale on the root, STEP and LINEAR keys at
// uneven times, the default channels (positions on the root, Z Y X rotations).
// A two-joint glTF written by hand (not by our writer), its buffer inline as a data URI.
std::string ForeignGltf() {
  // Buffer (float32 LE), base64: times [0, 0.5, 1.0] | root translation 3 × vec3 | child rotation
  // 3 × vec4 (about z: 0°, 90°, 180°).
  std::vector<float> data = {0.0f, 0.5f, 1.0f,                                        //
                             0,    0,    0,    1, 0, 0, 2,           0,           0,  //
                             0,    0,    0,    1, 0, 0, 0.70710678f, 0.70710678f, 0, 0, 1, 0};
  std::string bytes(reinterpret_cast<const char*>(data.data()), data.size() * 4);
  static const char* kB64 = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string b64;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    const unsigned n = (static_cast<unsigned char>(bytes[i]) << 16) |
                       (i + 1 < bytes.size() ? static_cast<unsigned char>(bytes[i + 1]) << 8 : 0) |
                       (i + 2 < bytes.size() ? static_cast<unsigned char>(bytes[i + 2]) : 0);
    b64 += kB64[(n >> 18) & 63];
    b64 += kB64[(n >> 12) & 63];
    b64 += i + 1 < bytes.size() ? kB64[(n >> 6) & 63] : '=';
    b64 += i + 2 < bytes.size() ? kB64[n & 63] : '=';
  }
  return R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
    "nodes": [{"name": "root", "scale": [0.5, 0.5, 0.5], "children": [1]},
              {"name": "child", "translation": [0, 4, 0]}],
    "buffers": [{"byteLength": )" +
         std::to_string(bytes.size()) + R"(, "uri": "data:application/octet-stream;base64,)" + b64 +
         R"("}],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 12},
                    {"buffer": 0, "byteOffset": 12, "byteLength": 36},
                    {"buffer": 0, "byteOffset": 48, "byteLength": 48}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "SCALAR",
                   "min": [0], "max": [1]},
                  {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC3"},
                  {"bufferView": 2, "componentType": 5126, "count": 3, "type": "VEC4"}],
    "animations": [{"name": "a", "channels": [
        {"sampler": 0, "target": {"node": 0, "path": "translation"}},
        {"sampler": 1, "target": {"node": 1, "path": "rotation"}}],
      "samplers": [{"input": 0, "output": 1, "interpolation": "STEP"},
                   {"input": 0, "output": 2, "interpolation": "LINEAR"}]}]})";
}

TEST(GltfTest, ForeignGltfUsesTheDocumentedDefaults) {
  const std::string gltf = ForeignGltf();
  GltfReadOptions options;
  options.frame_time = 0.25;
  absl::StatusOr<std::vector<GltfMotion>> read = ParseGltf(gltf, "foreign.gltf", ".", options);
  ASSERT_TRUE(read.ok()) << read.status();
  ASSERT_EQ(read->size(), 1u);
  const Motion& m = (*read)[0].motion;
  EXPECT_EQ((*read)[0].id, "root");
  ASSERT_EQ(m.num_frames(), 5);  // 0 … 1 s at 0.25 s
  const Skeleton& sk = m.skeleton();
  ASSERT_EQ(sk.num_joints(), 2);
  EXPECT_EQ(sk.joint(0).channels.size(), 6u);  // positions + Z Y X
  EXPECT_EQ(sk.joint(0).channels[3], ChannelType::kZrotation);
  EXPECT_EQ(sk.joint(1).channels.size(), 3u);
  // The root's scale (0.5) is folded into its child's offset; its own translation is in the
  // parent frame, unscaled. STEP: frame 1 (0.25 s) holds the first key, frame 2 (0.5 s) the second.
  EXPECT_NEAR((sk.joint(1).offset - Vec3(0, 2, 0)).norm(), 0, 1e-7);
  EXPECT_NEAR((m.LocalTranslation(1, 0) - Vec3(0, 0, 0)).norm(), 0, 1e-7);
  EXPECT_NEAR((m.LocalTranslation(2, 0) - Vec3(1, 0, 0)).norm(), 0, 1e-7);
  EXPECT_NEAR((m.LocalTranslation(4, 0) - Vec3(2, 0, 0)).norm(), 0, 1e-7);
  // LINEAR rotation keys are slerped: 45° at 0.25 s, 135° at 0.75 s.
  const Quat z45(Eigen::AngleAxisd(kPi / 4, Vec3::UnitZ()));
  const Quat z135(Eigen::AngleAxisd(3 * kPi / 4, Vec3::UnitZ()));
  EXPECT_LT(AngleDeg(m.LocalRotation(1, 1), z45), 1e-4);
  EXPECT_LT(AngleDeg(m.LocalRotation(3, 1), z135), 1e-4);
}

// Offsets and counts near 2^64 used to wrap the bounds check (a read before the buffer, a crash);
// a tiny sampling step used to allocate frames × channels without bound (found by
// scripts/probe_reliability.py).
TEST(GltfTest, HugeOffsetsCountsAndFrameCountsAreRefused) {
  const std::string gltf = ForeignGltf();
  auto with = [&](const std::string& from, const std::string& to) {
    std::string g = gltf;
    const size_t at = g.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return at == std::string::npos ? g : g.replace(at, from.size(), to);
  };
  for (
      const std::string& g :
      {with(R"("byteOffset": 12, "byteLength": 36)",
            R"("byteOffset": 18446744073709543616, "byteLength": 36)"),
       with(R"("byteOffset": 12, "byteLength": 36)",
            R"("byteOffset": 12, "byteLength": 18446744073709551600)"),
       with(
           R"("bufferView": 1, "componentType": 5126, "count": 3)",
           R"("bufferView": 1, "byteOffset": 18446744073709551600, "componentType": 5126, "count": 3)"),
       with(R"("bufferView": 1, "componentType": 5126, "count": 3)",
            R"("bufferView": 1, "componentType": 5126, "count": 1152921504606846977)")}) {
    absl::StatusOr<std::vector<GltfMotion>> r = ParseGltf(g, "huge.gltf", ".");
    ASSERT_FALSE(r.ok());
    EXPECT_NE(r.status().message().find("huge.gltf"), std::string::npos) << r.status();
  }
  GltfReadOptions options;
  options.frame_time = 0.001;  // 1,001 frames × 9 channels
  options.max_channel_values = 9000;
  absl::StatusOr<std::vector<GltfMotion>> r = ParseGltf(gltf, "fine.gltf", ".", options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(r.status().message().find("1001 frames of 9 channels"), std::string::npos)
      << r.status();
  options.max_channel_values = 9009;
  EXPECT_TRUE(ParseGltf(gltf, "fine.gltf", ".", options).ok());
}

// tinygltf's JSON parser recursed once per '[' and a 100 000-deep file overflowed the stack (found
// by scripts/probe_reliability.py); a GLB followed by junk was read as if the junk were not there.
TEST(GltfTest, DeepJsonAndGlbLengthMismatchAreRefused) {
  const std::string deep =
      "{\"asset\": {\"version\": \"2.0\"}, \"extras\": " + std::string(100000, '[') +
      std::string(100000, ']') + "}";
  absl::StatusOr<std::vector<GltfMotion>> r = ParseGltf(deep, "deep.gltf", ".");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("deep.gltf:1:"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("nested deeper than"), std::string::npos) << r.status();
  // The same JSON as a GLB's JSON chunk (padded to 4 bytes with spaces, as the format says).
  std::string json = deep;
  while (json.size() % 4) json += ' ';
  auto u32 = [](uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  const std::string glb = "glTF" + u32(2) + u32(static_cast<uint32_t>(20 + json.size())) +
                          u32(static_cast<uint32_t>(json.size())) + "JSON" + json;
  r = ParseGltf(glb, "deep.glb", ".");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("nested deeper than"), std::string::npos) << r.status();
  // A readable GLB, then the same with bytes after it.
  Skeleton sk({Joint{"root", -1, Vec3::Zero(), {ChannelType::kZrotation}, 0, Vec3(0, 0.1, 0)}});
  Motion m(sk, 1.0 / 30, Motion::ChannelMatrix::Zero(3, 1));
  GltfClip clip;
  clip.motions.push_back({"m", &m});
  absl::StatusOr<std::string> good = FormatGlb(clip);
  ASSERT_TRUE(good.ok()) << good.status();
  ASSERT_TRUE(ParseGltf(*good, "good.glb", ".").ok());
  r = ParseGltf(*good + std::string(1000, 'x'), "junk.glb", ".");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("junk.glb: the GLB header says"), std::string::npos)
      << r.status();
}

TEST(GltfTest, MalformedFilesAreRefusedWithTheirName) {
  Skeleton sk({Joint{"root",
                     -1,
                     Vec3::Zero(),
                     {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition,
                      ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation},
                     0,
                     Vec3(0, 0.1, 0)}});
  Motion::ChannelMatrix ch = Motion::ChannelMatrix::Zero(20, 6);
  for (int f = 0; f < 20; ++f) ch(f, 3) = 4.0 * f;
  Motion m(sk, 1.0 / 30, ch);
  GltfClip clip;
  clip.motions.push_back({"m", &m});
  absl::StatusOr<std::string> glb = FormatGlb(clip);
  ASSERT_TRUE(glb.ok()) << glb.status();
  // Every truncation, and random byte flips (fixed seed): an error naming the file, or (a flip in
  // a float) a clip; never a crash.
  for (size_t n = 0; n < glb->size(); n += std::max<size_t>(1, glb->size() / 97)) {
    absl::StatusOr<std::vector<GltfMotion>> r = ParseGltf(glb->substr(0, n), "cut.glb", ".");
    ASSERT_FALSE(r.ok()) << n;
    EXPECT_NE(r.status().message().find("cut.glb"), std::string::npos) << r.status();
  }
  std::mt19937 rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    std::string b = *glb;
    for (int k = 0; k < 4; ++k) b[rng() % b.size()] = static_cast<char>(rng());
    absl::StatusOr<std::vector<GltfMotion>> r = ParseGltf(b, "flipped.glb", ".");
    if (!r.ok()) {
      EXPECT_NE(r.status().message().find("flipped.glb"), std::string::npos);
    }
  }
  EXPECT_FALSE(ParseGltf("not json", "text.gltf", ".").ok());
  EXPECT_FALSE(ParseGltf(R"({"asset": {"version": "2.0"}, "nodes": []})", "empty.gltf", ".").ok());
  // NaN in the clip is refused at writing.
  Motion bad = m;
  bad.mutable_channels()(3, 4) = std::nan("");
  GltfClip bad_clip;
  bad_clip.motions.push_back({"bad", &bad});
  EXPECT_FALSE(FormatGlb(bad_clip).ok());
  EXPECT_FALSE(FormatGlb(GltfClip{}).ok());
}

}  // namespace
}  // namespace fingersynth
