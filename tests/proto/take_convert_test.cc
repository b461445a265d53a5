// The core-type conversions of proto/convert.h (transforms, motions, meshes, takes, wrist
// trajectories, sides): exact round trips, messages checked against values built by hand, and
// every malformed input refused with InvalidArgument (ResourceExhausted for limits) naming the
// field.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "proto/convert.h"
#include "tests/proto/test_take.h"

namespace fingersynth::proto {
namespace {

using fingersynth::testing::IsError;
using fingersynth::testing::MakeOddMotion;
using fingersynth::testing::MakeTestTake;
using fingersynth::testing::SameBits;
using fingersynth::testing::SameMatrix;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr auto kInvalid = absl::StatusCode::kInvalidArgument;

// --- Transform --------------------------------------------------------------------------------

TEST(TransformConvert, RoundTripsBitForBitAsARowMajorMatrix) {
  const Iso3 t = fingersynth::testing::OddTransform(0.7, Vec3(0.1 + 1e-15, -2.5, 1.0 / 3));
  pb::Transform msg;
  TransformToProto(t, &msg);
  ASSERT_EQ(msg.m_size(), 12);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c)
      EXPECT_TRUE(SameBits(msg.m(4 * r + c), t.matrix()(r, c))) << r << "," << c;
  }
  auto back = TransformFromProto(msg, "pose");
  ASSERT_TRUE(back.ok()) << back.status();
  for (int i = 0; i < 16; ++i)
    EXPECT_TRUE(SameBits(back->matrix().data()[i], t.matrix().data()[i])) << i;
}

TEST(TransformConvert, MalformedMatricesNameTheField) {
  pb::Transform msg;
  TransformToProto(Iso3::Identity(), &msg);
  pb::Transform short_one = msg;
  short_one.mutable_m()->RemoveLast();
  EXPECT_TRUE(
      IsError(TransformFromProto(short_one, "pose").status(), kInvalid, "pose.m: needs 12 values"));
  pb::Transform nan = msg;
  nan.set_m(7, kNaN);
  EXPECT_TRUE(
      IsError(TransformFromProto(nan, "pose").status(), kInvalid, "pose.m: value 7 is not finite"));
  pb::Transform scaled = msg;
  scaled.set_m(0, 2.0);
  EXPECT_TRUE(IsError(TransformFromProto(scaled, "pose").status(), kInvalid,
                      "pose.m: the rotation part is not"));
  pb::Transform mirrored = msg;
  mirrored.set_m(0, -1.0);  // orthonormal, determinant −1
  EXPECT_TRUE(IsError(TransformFromProto(mirrored, "pose").status(), kInvalid, "not a rotation"));
  EXPECT_TRUE(IsError(TransformFromProto(pb::Transform(), "pose").status(), kInvalid, "pose.m"));
}

// --- Motion -----------------------------------------------------------------------------------

TEST(MotionConvert, AHandBuiltMotionGivesTheExpectedMessage) {
  Joint root;
  root.name = "root";
  root.offset = Vec3(0.5, 1.25, -3);
  root.channels = {ChannelType::kXposition, ChannelType::kYposition, ChannelType::kZposition,
                   ChannelType::kZrotation, ChannelType::kXrotation, ChannelType::kYrotation};
  Joint leaf;
  leaf.name = "leaf";
  leaf.parent = 0;
  leaf.offset = Vec3(0, 0.125, 0);
  leaf.channels = {ChannelType::kYrotation};
  leaf.end_site = Vec3(0, 0, 0.0625);
  Motion::ChannelMatrix ch(2, 7);
  ch << 1, 2, 3, 10, 20, 30, 45,  //
      -1, -2, -3, -10, -20, -30, -0.0;
  const Motion motion(Skeleton({root, leaf}), 0.25, ch);
  pb::Motion msg;
  MotionToProto(motion, "m", &msg);
  EXPECT_EQ(msg.id(), "m");
  EXPECT_EQ(msg.frame_time_s(), 0.25);
  EXPECT_EQ(msg.num_frames(), 2);
  ASSERT_EQ(msg.skeleton().joints_size(), 2);
  const pb::Joint& r = msg.skeleton().joints(0);
  EXPECT_EQ(r.name(), "root");
  EXPECT_EQ(r.parent(), -1);
  EXPECT_EQ(r.offset().x(), 0.5);
  EXPECT_EQ(r.offset().y(), 1.25);
  EXPECT_EQ(r.offset().z(), -3);
  EXPECT_EQ(std::vector<std::string>(r.channels().begin(), r.channels().end()),
            (std::vector<std::string>{"Xposition", "Yposition", "Zposition", "Zrotation",
                                      "Xrotation", "Yrotation"}));
  EXPECT_FALSE(r.has_end_site());
  const pb::Joint& l = msg.skeleton().joints(1);
  EXPECT_EQ(l.parent(), 0);
  ASSERT_EQ(l.channels_size(), 1);
  EXPECT_EQ(l.channels(0), "Yrotation");
  ASSERT_TRUE(l.has_end_site());
  EXPECT_EQ(l.end_site().z(), 0.0625);
  const std::vector<double> want = {1, 2, 3, 10, 20, 30, 45, -1, -2, -3, -10, -20, -30, -0.0};
  ASSERT_EQ(msg.channels_size(), static_cast<int>(want.size()));
  for (size_t i = 0; i < want.size(); ++i)
    EXPECT_TRUE(SameBits(msg.channels(i), want[i])) << i;  // row-major, −0 kept
}

TEST(MotionConvert, RoundTripsBitForBit) {
  const Motion motion = MakeOddMotion(9);
  pb::Motion msg;
  MotionToProto(motion, "body", &msg);
  auto back = MotionFromProto(msg, "m", TakeLimits{});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(SameBits(back->frame_time(), motion.frame_time()));
  EXPECT_TRUE(SameMatrix(back->channels(), motion.channels()));
  ASSERT_EQ(back->skeleton().num_joints(), motion.skeleton().num_joints());
  for (int j = 0; j < motion.skeleton().num_joints(); ++j) {
    const Joint& a = back->skeleton().joint(j);
    const Joint& b = motion.skeleton().joint(j);
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.parent, b.parent);
    EXPECT_EQ(a.channels, b.channels);
    EXPECT_EQ(a.first_channel, b.first_channel);
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(SameBits(a.offset[k], b.offset[k]));
    ASSERT_EQ(a.end_site.has_value(), b.end_site.has_value()) << a.name;
    if (a.end_site) {
      EXPECT_EQ(*a.end_site, *b.end_site);
    }
  }
}

TEST(MotionConvert, MalformedMotionsNameTheFieldAndFrame) {
  pb::Motion good;
  MotionToProto(MakeOddMotion(4), "body", &good);
  const int cols = good.channels_size() / 4;
  auto expect = [&](const pb::Motion& m, absl::StatusCode code, const std::string& mention) {
    EXPECT_TRUE(
        IsError(MotionFromProto(m, "take.motions[0]", TakeLimits{}).status(), code, mention));
  };
  {
    pb::Motion m = good;
    m.set_channels(2 * cols + 5, kNaN);
    // Column 5 is the root's Yrotation (3 position channels, then Z X Y rotations).
    expect(
        m, kInvalid,
        "take.motions[0].channels: frame 2, channel 5 (Yrotation of joint 'Hips') is not a finite");
  }
  {
    pb::Motion m = good;
    m.set_channels(3 * cols + 9, std::numeric_limits<double>::infinity());
    expect(m, kInvalid, "take.motions[0].channels: frame 3, channel 9");
  }
  {
    pb::Motion m = good;
    m.mutable_channels()->RemoveLast();
    expect(m, kInvalid,
           absl::StrCat("take.motions[0].channels: has ", 4 * cols - 1,
                        " values, expected 4 frames × ", cols, " channels"));
  }
  {
    pb::Motion m = good;
    m.set_num_frames(0);
    m.clear_channels();
    expect(m, kInvalid, "take.motions[0].num_frames: a motion needs at least one frame");
  }
  {
    pb::Motion m = good;
    m.set_frame_time_s(0);
    expect(m, kInvalid, "take.motions[0].frame_time_s");
    m.set_frame_time_s(kNaN);
    expect(m, kInvalid, "take.motions[0].frame_time_s");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->mutable_joints(3)->set_channels(0, "Wrotation");
    expect(m, kInvalid,
           "take.motions[0].skeleton.joints[3].channels[0]: unknown channel 'Wrotation'");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->mutable_joints(3)->set_channels(1, m.skeleton().joints(3).channels(0));
    expect(m, kInvalid, "take.motions[0].skeleton.joints[3].channels[1]");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->mutable_joints(2)->set_parent(5);  // not an earlier joint
    expect(
        m, kInvalid,
        "take.motions[0].skeleton.joints[2].parent: 5 must be -1 or the index of an earlier joint");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->mutable_joints(2)->set_name(m.skeleton().joints(1).name());
    expect(m, kInvalid, "take.motions[0].skeleton.joints[2].name");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->mutable_joints(1)->mutable_offset()->set_y(kNaN);
    expect(m, kInvalid, "take.motions[0].skeleton.joints[1].offset");
  }
  {
    pb::Motion m = good;
    m.mutable_skeleton()->clear_joints();
    expect(m, kInvalid, "take.motions[0].skeleton: has no joints");
  }
  {  // Limits: frames and joints.
    TakeLimits limits;
    limits.max_frames = 3;
    EXPECT_TRUE(IsError(MotionFromProto(good, "m", limits).status(),
                        absl::StatusCode::kResourceExhausted,
                        "m.num_frames: 4 frames, above the limit of 3"));
    limits = TakeLimits{};
    limits.max_joints = 2;
    EXPECT_TRUE(IsError(MotionFromProto(good, "m", limits).status(),
                        absl::StatusCode::kResourceExhausted, "m.skeleton"));
  }
}

TEST(MotionConvert, ChannelsAreCheckedBeforeTheMatrixIsAllocated) {
  // A message that claims many frames but carries few values: refused by its count.
  pb::Motion m;
  MotionToProto(MakeOddMotion(1), "body", &m);
  m.set_num_frames(200000);
  EXPECT_TRUE(IsError(MotionFromProto(m, "m", TakeLimits{}).status(), kInvalid, "m.channels: has"));
}

// --- Mesh -------------------------------------------------------------------------------------

TEST(MeshConvert, RoundTripsBitForBit) {
  TriangleMesh mesh =
      fingersynth::testing::MakeBoxMesh(Vec3(-0.1, 1.0 / 3, 0), Vec3(0.2 + 1e-16, 0.5, 1e-300));
  pb::Mesh msg;
  MeshToProto(mesh, &msg);
  EXPECT_EQ(msg.vertices_size(), 3 * static_cast<int>(mesh.vertices.size()));
  EXPECT_EQ(msg.faces_size(), 3 * static_cast<int>(mesh.faces.size()));
  auto back = MeshFromProto(msg, "mesh", TakeLimits{});
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->vertices.size(), mesh.vertices.size());
  for (size_t i = 0; i < mesh.vertices.size(); ++i) {
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(SameBits(back->vertices[i][k], mesh.vertices[i][k]));
  }
  EXPECT_EQ(back->faces, mesh.faces);
}

TEST(MeshConvert, MalformedMeshesNameTheField) {
  pb::Mesh good;
  MeshToProto(fingersynth::testing::MakeBoxMesh(Vec3(0, 0, 0), Vec3(1, 1, 1)), &good);
  auto expect = [&](const pb::Mesh& m, absl::StatusCode code, const std::string& mention) {
    EXPECT_TRUE(
        IsError(MeshFromProto(m, "take.colliders[0].mesh", TakeLimits{}).status(), code, mention));
  };
  pb::Mesh m = good;
  m.add_vertices(1.0);
  expect(m, kInvalid, "take.colliders[0].mesh.vertices: needs 3 values per vertex");
  m = good;
  m.add_faces(0);
  expect(m, kInvalid, "take.colliders[0].mesh.faces: needs 3 indices per triangle");
  m = good;
  m.set_faces(4, 8);  // 8 vertices: 0 … 7
  expect(m, kInvalid, "take.colliders[0].mesh.faces: triangle 1 refers to vertex 8 of 8");
  m = good;
  m.set_faces(0, -1);
  expect(m, kInvalid, "triangle 0 refers to vertex -1");
  m = good;
  m.set_vertices(7, kNaN);
  expect(m, kInvalid, "take.colliders[0].mesh.vertices: vertex 2 is not finite");
  m = good;
  m.clear_faces();
  expect(m, kInvalid, "take.colliders[0].mesh.faces: a mesh needs at least one triangle");
  TakeLimits limits;
  limits.max_mesh_faces = 11;
  EXPECT_TRUE(IsError(MeshFromProto(good, "mesh", limits).status(),
                      absl::StatusCode::kResourceExhausted, "above the limits"));
}

// --- Take -------------------------------------------------------------------------------------

TEST(TakeConvert, RoundTripsEveryMotionHandAndCollider) {
  const Take take = MakeTestTake();
  pb::Take msg;
  TakeToProto(take, &msg);
  auto back = TakeFromProto(msg, TakeFromProtoOptions{});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->name, take.name);
  ASSERT_EQ(back->motions.size(), take.motions.size());
  for (size_t i = 0; i < take.motions.size(); ++i) {
    EXPECT_EQ(back->motions[i].id, take.motions[i].id);
    EXPECT_TRUE(
        SameMatrix(back->motions[i].motion->channels(), take.motions[i].motion->channels()));
    EXPECT_TRUE(
        SameBits(back->motions[i].motion->frame_time(), take.motions[i].motion->frame_time()));
  }
  ASSERT_EQ(back->hands.size(), take.hands.size());
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& a = back->hands[h];
    const TakeHand& b = take.hands[h];
    EXPECT_EQ(a.side, b.side);
    EXPECT_EQ(a.motion, b.motion);
    EXPECT_EQ(a.map.wrist, b.map.wrist);
    EXPECT_EQ(a.map.fingers, b.map.fingers);
    EXPECT_EQ(a.map.tips, b.map.tips);
    EXPECT_EQ(a.resolved.wrist, b.resolved.wrist);
    EXPECT_EQ(a.resolved.fingers, b.resolved.fingers);
  }
  ASSERT_EQ(back->colliders.size(), take.colliders.size());
  for (size_t c = 0; c < take.colliders.size(); ++c) {
    SCOPED_TRACE(take.colliders[c].name);
    const Collider& a = back->colliders[c];
    const Collider& b = take.colliders[c];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.class_name, b.class_name);
    EXPECT_EQ(a.pose.kind, b.pose.kind);
    for (int i = 0; i < 16; ++i)
      EXPECT_TRUE(SameBits(a.pose.offset.matrix().data()[i], b.pose.offset.matrix().data()[i]));
    EXPECT_EQ(a.pose.motion, b.pose.motion);
    EXPECT_EQ(a.pose.joint, b.pose.joint);
    EXPECT_EQ(a.pose.joint_name, b.pose.joint_name);
    ASSERT_EQ(a.pose.track != nullptr, b.pose.track != nullptr);
    if (b.pose.track) {
      EXPECT_TRUE(SameMatrix(a.pose.track->channels(), b.pose.track->channels()));
    }
    const TriangleMesh& ma = a.geometry->mesh();
    const TriangleMesh& mb = b.geometry->mesh();
    ASSERT_EQ(ma.vertices.size(), mb.vertices.size());
    for (size_t v = 0; v < mb.vertices.size(); ++v) {
      for (int k = 0; k < 3; ++k) EXPECT_TRUE(SameBits(ma.vertices[v][k], mb.vertices[v][k]));
    }
    EXPECT_EQ(ma.faces, mb.faces);
  }
  // And the world poses agree at every frame.
  for (int f = 0; f < take.num_frames(); ++f) {
    for (size_t c = 0; c < take.colliders.size(); ++c) {
      EXPECT_TRUE(back->ColliderPose(static_cast<int>(c), f).matrix() ==
                  take.ColliderPose(static_cast<int>(c), f).matrix());
    }
  }
}

TEST(TakeConvert, MalformedTakesNameTheField) {
  pb::Take good;
  TakeToProto(MakeTestTake(6), &good);
  auto expect = [&](const pb::Take& t, absl::StatusCode code, const std::string& mention) {
    EXPECT_TRUE(IsError(TakeFromProto(t, TakeFromProtoOptions{}).status(), code, mention));
  };
  pb::Take t = good;
  t.clear_motions();
  expect(t, kInvalid, "take.motions: a take needs at least one motion");
  t = good;
  *t.add_motions() = good.motions(0);
  expect(t, kInvalid, "take.motions[1].id: 'body' used twice");
  t = good;
  t.mutable_motions(0)->set_id("");
  expect(t, kInvalid, "take.motions[0].id: empty");
  t = good;
  t.mutable_hands(1)->set_side("middle");
  expect(t, kInvalid, "take.hands[1].side: must be \"left\" or \"right\", got 'middle'");
  t = good;
  t.mutable_hands(1)->set_side(good.hands(0).side());
  expect(t, kInvalid, "take.hands[1].side: two hands with the same side");
  t = good;
  t.mutable_hands(0)->set_motion("legs");
  expect(t, kInvalid, "take.hands[0].motion: no motion with id 'legs'");
  t = good;
  t.mutable_hands(0)->add_tips("LeftHandIndex4");
  expect(t, kInvalid, "take.hands[0].tips: needs 0 or 5 entries, got 1");
  t = good;
  t.mutable_hands(0)->set_index(1, "NoSuchJoint");
  expect(t, kInvalid, "take.hands[0]: ");
  t = good;
  t.mutable_colliders(0)->set_class_name("");
  expect(t, kInvalid, "take.colliders[0].class_name: empty");
  t = good;
  t.mutable_colliders(1)->set_name(good.colliders(0).name());
  expect(t, kInvalid, "take.colliders[1].name: 'table' used twice");
  t = good;
  t.mutable_colliders(0)->clear_mesh();
  expect(t, kInvalid, "take.colliders[0]: needs a mesh or a catalog_class");
  t = good;
  t.mutable_colliders(0)->set_catalog_class("cup");
  expect(t, absl::StatusCode::kFailedPrecondition,
         "take.colliders[0].catalog_class: this server has no mesh catalog");
  t = good;
  t.mutable_colliders(0)->clear_pose();
  expect(t, kInvalid, "take.colliders[0].pose: needs static_pose, joint or track");
  t = good;
  t.mutable_colliders(0)->mutable_pose()->mutable_static_pose()->set_m(3, kNaN);
  expect(t, kInvalid, "take.colliders[0].pose.static_pose.m: value 3 is not finite");
  t = good;
  t.mutable_colliders(1)->mutable_pose()->mutable_joint()->set_motion("legs");
  expect(t, kInvalid, "take.colliders[1].pose.joint.motion: no motion with id 'legs'");
  t = good;
  t.mutable_colliders(1)->mutable_pose()->mutable_joint()->set_joint("Neck");
  expect(t, kInvalid, "take.colliders[1].pose.joint.joint: no joint 'Neck'");
  t = good;
  t.mutable_colliders(2)->mutable_pose()->mutable_track()->mutable_motion()->set_channels(3, kNaN);
  expect(t, kInvalid, "take.colliders[2].pose.track.motion.channels: frame 0, channel 3");
  TakeLimits limits;
  limits.max_colliders = 2;
  TakeFromProtoOptions options;
  options.limits = limits;
  EXPECT_TRUE(IsError(TakeFromProto(good, options).status(), absl::StatusCode::kResourceExhausted,
                      "take.colliders: 3 colliders, above the limit of 2"));
}

// Found by fuzz/fuzz_request.cc (fuzz/regressions/fuzz_request/synthesize_palm_of_needles): the
// fuzzer moved most vertices of a closed palm mesh onto lines hundreds of metres long, so that a
// quarter of its faces had no area and the mesh stayed closed. Every inside test then fell back to
// exact arithmetic (CGAL's filtered predicates cannot decide a zero determinant) and retried: 32
// frames took 14 s in a release server instead of 0.04 s (the kept input is cut to 4 frames). A
// file loader drops faces of no area (MeshLoadOptions::degenerate_area_m2); inline meshes skipped
// that. Now they do the same.
TEST(TakeConvert, FuzzInlineMeshFacesOfNoAreaAreDroppedAsByTheLoaders) {
  pb::Take good;
  TakeToProto(MakeTestTake(6), &good);
  pb::Take t = good;
  pb::Mesh* cup = t.mutable_colliders(2)->mutable_mesh();
  const int n = cup->vertices_size() / 3;
  for (int k = 0; k < 3; ++k) {  // the midpoint of vertices 0 and 1
    cup->add_vertices(0.5 * (cup->vertices(k) + cup->vertices(3 + k)));
  }
  for (int v : {0, 1, n}) cup->add_faces(v);  // no area
  auto back = TakeFromProto(t, TakeFromProtoOptions{});
  ASSERT_TRUE(back.ok()) << back.status();
  const TriangleMesh& mesh = back->colliders[2].geometry->mesh();
  EXPECT_EQ(mesh.faces.size(), 12u);
  EXPECT_EQ(mesh.dropped_degenerate_faces, 1);
  EXPECT_TRUE(mesh.closed());
  // Only faces of no area: an error naming the collider.
  cup->clear_faces();
  for (int v : {0, 1, n}) cup->add_faces(v);
  EXPECT_TRUE(IsError(TakeFromProto(t, TakeFromProtoOptions{}).status(), kInvalid,
                      "take.colliders[2].mesh: no faces left after dropping 1 degenerate"));
  // The same threshold as the loaders' (1e-14 m²): a sliver of 1e-15 m² goes too.
  t = good;
  cup = t.mutable_colliders(2)->mutable_mesh();
  for (double x : {0.0, 0.0, 0.0, 1e-5, 0.0, 0.0, 0.0, 2e-10, 0.0}) cup->add_vertices(x);
  for (int v : {n, n + 1, n + 2}) cup->add_faces(v);
  back = TakeFromProto(t, TakeFromProtoOptions{});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->colliders[2].geometry->mesh().dropped_degenerate_faces, 1);
}

// Found by fuzz/fuzz_request.cc (fuzz/regressions/fuzz_request/synthesize_head_mesh_1e293): an
// inline mesh with a vertex at 1e293 m, finite, made every squared distance to it infinite; the
// request ran for minutes. It is refused with the collider and vertex named.
TEST(TakeConvert, FuzzInlineMeshBeyondTheCoordinateBoundIsRefused) {
  pb::Take t;
  TakeToProto(MakeTestTake(6), &t);
  t.mutable_colliders(1)->mutable_mesh()->set_vertices(4, -1e293);  // vertex 1, y
  EXPECT_TRUE(IsError(TakeFromProto(t, TakeFromProtoOptions{}).status(), kInvalid,
                      "take.colliders[1].mesh: vertex 1 has a coordinate beyond ±1e+06 m"));
}

TEST(TakeConvert, CatalogClassesGoThroughTheCatalog) {
  pb::Take t;
  TakeToProto(MakeTestTake(4), &t);
  t.mutable_colliders(0)->set_catalog_class("table");
  TakeFromProtoOptions options;
  const Take reference = MakeTestTake(4);
  options.catalog =
      [&](const std::string& cls) -> absl::StatusOr<std::shared_ptr<const MeshGeometry>> {
    if (cls != "table") return absl::NotFoundError("no class '" + cls + "'");
    return std::dynamic_pointer_cast<const MeshGeometry>(reference.colliders[0].geometry);
  };
  auto take = TakeFromProto(t, options);
  ASSERT_TRUE(take.ok()) << take.status();
  EXPECT_EQ(take->colliders[0].geometry, reference.colliders[0].geometry);
  EXPECT_EQ(take->colliders[0].mesh_path, "catalog:table");
  t.mutable_colliders(0)->set_catalog_class("sofa");
  EXPECT_TRUE(IsError(TakeFromProto(t, options).status(), absl::StatusCode::kFailedPrecondition,
                      "take.colliders[0].catalog_class: no class 'sofa'"));
}

// --- Wrist trajectory -------------------------------------------------------------------------

TEST(TrajectoryConvert, RoundTripsExactlyForUnitQuaternions) {
  WristTrajectory t;
  t.positions = {Vec3(0.1, 0.2 + 1e-16, 1.0 / 3), Vec3(-0.0, 5e-324, 1e10), Vec3(1, 2, 3)};
  // Exactly unit in binary: normalising them changes no bit.
  t.rotations = {Quat(1, 0, 0, 0), Quat(0.5, -0.5, 0.5, 0.5), Quat(0, 0, 0, -1)};
  pb::WristTrajectory msg;
  TrajectoryToProto(t, &msg);
  ASSERT_EQ(msg.positions_size(), 9);
  ASSERT_EQ(msg.rotations_size(), 12);
  EXPECT_EQ(msg.rotations(4), 0.5);  // w x y z
  EXPECT_EQ(msg.rotations(5), -0.5);
  auto back = TrajectoryFromProto(msg, "q", 100);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), 3);
  for (int i = 0; i < 3; ++i) {
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(SameBits(back->positions[i][k], t.positions[i][k]));
    EXPECT_TRUE(SameBits(back->rotations[i].w(), t.rotations[i].w()));
    EXPECT_TRUE(SameBits(back->rotations[i].x(), t.rotations[i].x()));
    EXPECT_TRUE(SameBits(back->rotations[i].y(), t.rotations[i].y()));
    EXPECT_TRUE(SameBits(back->rotations[i].z(), t.rotations[i].z()));
  }
}

TEST(TrajectoryConvert, NonUnitQuaternionsAreNormalised) {
  pb::WristTrajectory msg;
  for (int k = 0; k < 3; ++k) msg.add_positions(0);
  for (double v : {2.0, 0.0, 0.0, 0.0}) msg.add_rotations(v);
  auto back = TrajectoryFromProto(msg, "q", 10);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->rotations[0].w(), 1.0);
}

TEST(TrajectoryConvert, MalformedTrajectoriesNameTheFieldAndFrame) {
  WristTrajectory t;
  t.positions.assign(4, Vec3(0.1, 0.2, 0.3));
  t.rotations.assign(4, Quat::Identity());
  pb::WristTrajectory good;
  TrajectoryToProto(t, &good);
  auto expect = [&](const pb::WristTrajectory& m, absl::StatusCode code,
                    const std::string& mention) {
    EXPECT_TRUE(IsError(TrajectoryFromProto(m, "queries[2]", 100).status(), code, mention));
  };
  pb::WristTrajectory m = good;
  m.add_positions(1);
  expect(m, kInvalid, "queries[2].positions: needs 3 values per frame");
  m = good;
  m.mutable_rotations()->RemoveLast();
  expect(m, kInvalid, "queries[2].rotations: needs 4 values per frame (16), got 15");
  m = good;
  m.set_positions(7, kNaN);
  expect(m, kInvalid, "queries[2].positions: frame 2 is not finite");
  m = good;
  m.set_rotations(13, kNaN);
  expect(m, kInvalid, "queries[2].rotations: frame 3 is not finite");
  m = good;
  for (int k = 4; k < 8; ++k) m.set_rotations(k, 0);
  expect(m, kInvalid, "queries[2].rotations: frame 1 is a zero-norm quaternion");
  expect(pb::WristTrajectory(), kInvalid, "queries[2]: a trajectory needs at least one frame");
  EXPECT_TRUE(IsError(TrajectoryFromProto(good, "q", 3).status(),
                      absl::StatusCode::kResourceExhausted, "q: 4 frames, above the limit of 3"));
}

// --- Side -------------------------------------------------------------------------------------

TEST(SideConvert, NamesAndUnknownSides) {
  for (Side s : {Side::kLeft, Side::kRight}) {
    auto back = SideFromProto(SideName(s), "side");
    ASSERT_TRUE(back.ok());
    EXPECT_EQ(*back, s);
  }
  EXPECT_TRUE(IsError(SideFromProto("up", "hands[3].side").status(), kInvalid,
                      "hands[3].side: must be \"left\" or \"right\", got 'up'"));
  EXPECT_TRUE(IsError(SideFromProto("", "side").status(), kInvalid, "side: must be"));
}

}  // namespace
}  // namespace fingersynth::proto
