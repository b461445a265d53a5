#include "democap/generator.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "core/bvh.h"
#include "core/file_io.h"
#include "core/obj_writer.h"
#include "democap/hand_shape.h"
#include "democap/rig.h"
#include "democap/shapes.h"

namespace fingersynth::democap {
namespace {

using nlohmann::json;

// -------------------------------------------------------------------------------------------------
// Deterministic randomness, independent of the standard library's distributions.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed * 0x9E3779B97F4A7C15ull + 0x632BE59BD9B4E019ull) {}
  uint64_t Next() {  // splitmix64
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double Uniform(double lo = 0, double hi = 1) {
    return lo + (hi - lo) * ((Next() >> 11) * 0x1.0p-53);
  }
  int Int(int n) { return static_cast<int>(Next() % static_cast<uint64_t>(n)); }

 private:
  uint64_t state_;
};

double MinJerk(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * t * (10 - 15 * t + 6 * t * t);
}

Iso3 Pose3(const Vec3& p, const Quat& q) {
  Iso3 x = Iso3::Identity();
  x.translate(p);
  x.rotate(q);
  return x;
}

// Meshes are z-up; the world is y-up.
const Quat kZUpToYUp(Eigen::AngleAxisd(-kPi / 2, Vec3::UnitX()));

// -------------------------------------------------------------------------------------------------
// Scene catalog.

constexpr double kTableTop = 0.95;           // counter height, metres
const Vec3 kTableCentre(0, 0, 0.58);         // front edge at z = 0.23, clear of the resting hands
const Vec3 kTableSize(1.4, 0.7, kTableTop);  // x width, z depth (mesh y), height (mesh z)

struct ObjectSpec {
  std::string cls, size, file;
  std::shared_ptr<const MeshGeometry> geometry;
  double height = 0;
  bool ball = false, box = false;
  Vec3 box_size = Vec3::Zero();
  // Horizontal radius of the surface at height z (side grasps).
  std::function<double(double)> radius_at;
};

struct Catalog {
  std::vector<ObjectSpec> objects;
  std::shared_ptr<const MeshGeometry> table, head, palm[2];
  std::vector<std::pair<std::string, TriangleMesh>> files;  // meshes to write (name → mesh)
  Iso3 head_offset = Iso3::Identity(), palm_offset[2];
};

absl::StatusOr<std::shared_ptr<const MeshGeometry>> Add(Catalog* c, const std::string& name,
                                                        absl::StatusOr<TriangleMesh> mesh) {
  if (!mesh.ok()) return mesh.status();
  c->files.emplace_back(name, *mesh);
  return MeshGeometry::Build(*std::move(mesh));
}

absl::StatusOr<Catalog> MakeCatalog() {
  Catalog c;
  constexpr int kSeg = 48;
  auto object = [&](std::string cls, std::string size, absl::StatusOr<TriangleMesh> mesh,
                    double height, std::function<double(double)> radius_at) -> absl::Status {
    ObjectSpec s;
    s.cls = std::move(cls);
    s.size = std::move(size);
    s.file = s.cls + "_" + s.size + ".obj";
    s.height = height;
    s.radius_at = std::move(radius_at);
    FS_ASSIGN_OR_RETURN(s.geometry, Add(&c, s.file, std::move(mesh)));
    c.objects.push_back(std::move(s));
    return absl::OkStatus();
  };
  for (auto [size, r, h] : {std::tuple{"m", 0.040, 0.095}, std::tuple{"l", 0.044, 0.105}}) {
    FS_RETURN_IF_ERROR(object("mug", size, Mug(r, h, 0.004, 0.030, 0.006, kSeg), h,
                              [r = r](double) { return r; }));
  }
  for (auto [size, rb, rt, h] :
       {std::tuple{"m", 0.030, 0.040, 0.100}, std::tuple{"l", 0.034, 0.046, 0.120}}) {
    FS_RETURN_IF_ERROR(
        object("cup", size, Cup(rb, rt, h, 0.003, kSeg), h,
               [rb = rb, rt = rt, h = h](double z) { return rb + (rt - rb) * z / h; }));
  }
  for (auto [size, r, h] : {std::tuple{"m", 0.033, 0.21}, std::tuple{"l", 0.038, 0.25}}) {
    FS_RETURN_IF_ERROR(
        object("bottle", size, Bottle(r, h, 0.013, 0.07, kSeg), h, [r = r](double) { return r; }));
  }
  for (auto [size, r] : {std::tuple{"m", 0.040}, std::tuple{"l", 0.055}}) {
    auto sphere = Sphere(r, 3);
    if (sphere.ok()) {
      for (Vec3& v : sphere->vertices) v.z() += r;  // stand on the table like the others
    }
    FS_RETURN_IF_ERROR(
        object("ball", size, std::move(sphere), 2 * r, [r = r](double) { return r; }));
    c.objects.back().ball = true;
  }
  for (auto [size, sx, sy, sz] :
       {std::tuple{"m", 0.060, 0.060, 0.100}, std::tuple{"l", 0.075, 0.050, 0.140}}) {
    FS_RETURN_IF_ERROR(
        object("box", size, Box(Vec3(sx, sy, sz)), sz, [sx = sx](double) { return sx / 2; }));
    c.objects.back().box = true;
    c.objects.back().box_size = Vec3(sx, sy, sz);
  }
  for (auto [size, r, h] : {std::tuple{"m", 0.033, 0.115}, std::tuple{"l", 0.042, 0.100}}) {
    FS_RETURN_IF_ERROR(object("can", size, Cylinder(r, h, kSeg), h, [r = r](double) { return r; }));
  }
  FS_ASSIGN_OR_RETURN(c.table, Add(&c, "table.obj", Box(kTableSize)));
  FS_ASSIGN_OR_RETURN(c.head, Add(&c, "head.obj", Ellipsoid(Vec3(0.078, 0.105, 0.095), 3)));
  c.head_offset = Pose3(Vec3(0, 0.085, 0.012), Quat::Identity());
  for (int s = 0; s < 2; ++s) {
    // A palm slab under each hand (for the other hand: clapping).
    FS_ASSIGN_OR_RETURN(c.palm[s], Add(&c, s == 0 ? "palm_left.obj" : "palm_right.obj",
                                       Ellipsoid(Vec3(0.048, 0.013, 0.043), 2)));
    c.palm_offset[s] = Pose3(Vec3(s == 0 ? 0.05 : -0.05, -0.006, 0.0), Quat::Identity());
  }
  return c;
}

// -------------------------------------------------------------------------------------------------
// Timelines: wrist keys with hand shapes, interpolated along minimum-jerk profiles.

struct ArmKey {
  double t = 0;
  Iso3 wrist = Iso3::Identity();  // hand joint pose: world, or head frame when head_relative
  bool head_relative = false;
  HandShape shape;
};

struct Modulation {  // periodic finger motion on top of the keys (scratching, tapping)
  double begin = 0, end = -1, hz = 3;
  std::array<double, 5> proximal = {0, 0, 0, 0, 0}, distal = {0, 0, 0, 0, 0};
};

struct ArmTrack {
  std::vector<ArmKey> keys;
  Modulation modulation;
  Vec3 pole = Vec3(0, -0.6, -1);
};

struct Attachment {  // an object held by a hand between two times
  int object = -1, side = -1;
  double grasp_t = 0, release_t = 0;
  Iso3 initial = Iso3::Identity();
  Iso3 in_hand = Iso3::Identity();  // object pose in the hand frame while held
};

struct Plan {
  int index = 0;
  std::string activity, name;
  double duration = 5;
  int frames = 0;
  double sway_phase = 0, sway_amp = 0.01, lean = 0;
  std::array<ArmTrack, 2> arms;
  Attachment held;
  bool eval = false;
  // Ground-truth contact phases: which hand touches which collider (by take collider name),
  // seconds.
  struct Contact {
    int side;
    std::string collider;
    double begin, end;
  };
  std::vector<Contact> contacts;
};

HandShape Relaxed() { return HandShape{}; }
HandShape Open() {
  HandShape s;
  s.proximal = {0.05, 0.05, 0.05, 0.05, 0.05};
  s.distal = {0.05, 0.08, 0.08, 0.08, 0.08};
  s.spread = {0, -0.4, -0.1, 0.2, 0.5};
  s.opposition = 0.55;
  return s;
}
HandShape Closed() {
  HandShape s;
  s.proximal = {0.8, 1.0, 1.0, 1.0, 1.0};
  s.distal = {0.9, 0.9, 0.9, 0.9, 0.9};
  s.spread = {0, -0.1, 0, 0.1, 0.2};
  s.opposition = 0.8;
  return s;
}

Pose BodyPose(const DemoRig& rig, const Plan& plan, double t) {
  Pose p = RestPose(rig);
  const double w = 2 * kPi;
  p.root +=
      Vec3(plan.sway_amp * std::sin(w * 0.21 * t + plan.sway_phase), 0.003 * std::sin(w * 0.4 * t),
           0.6 * plan.sway_amp * std::sin(w * 0.13 * t + 1.3 * plan.sway_phase));
  const double ramp = MinJerk(t / 0.6) * MinJerk((plan.duration - t) / 0.6);
  p.local[rig.spine] = Quat(
      Eigen::AngleAxisd(0.5 * plan.lean * ramp + 0.02 * std::sin(w * 0.17 * t), Vec3::UnitX()));
  p.local[rig.spine1] =
      Quat(Eigen::AngleAxisd(0.5 * plan.lean * ramp, Vec3::UnitX()) *
           Eigen::AngleAxisd(0.03 * std::sin(w * 0.11 * t + plan.sway_phase), Vec3::UnitY()));
  p.local[rig.neck] = Quat(Eigen::AngleAxisd(0.04 * std::sin(w * 0.23 * t), Vec3::UnitY()));
  p.local[rig.head] = Quat(
      Eigen::AngleAxisd(-0.6 * plan.lean * ramp + 0.03 * std::sin(w * 0.19 * t), Vec3::UnitX()));
  return p;
}

// Evaluates an arm track at time t: wrist world pose and hand shape.
void EvalArm(const ArmTrack& arm, double t, const Iso3& head, Iso3* wrist, HandShape* shape) {
  const auto& k = arm.keys;
  auto world = [&](const ArmKey& key) { return key.head_relative ? head * key.wrist : key.wrist; };
  size_t i = 0;
  while (i + 1 < k.size() && k[i + 1].t <= t) ++i;
  if (i + 1 >= k.size()) {
    *wrist = world(k.back());
    *shape = k.back().shape;
  } else {
    const double s = MinJerk((t - k[i].t) / std::max(1e-9, k[i + 1].t - k[i].t));
    const Iso3 a = world(k[i]), b = world(k[i + 1]);
    *wrist = Pose3(a.translation() + s * (b.translation() - a.translation()),
                   Quat(a.linear()).slerp(s, Quat(b.linear())));
    *shape = HandShape::Lerp(k[i].shape, k[i + 1].shape, s);
  }
  const Modulation& m = arm.modulation;
  if (t >= m.begin && t <= m.end) {
    const double env = MinJerk((t - m.begin) / 0.2) * MinJerk((m.end - t) / 0.2);
    const double phase = 0.5 - 0.5 * std::cos(2 * kPi * m.hz * (t - m.begin));
    for (int f = 0; f < 5; ++f) {
      shape->proximal[f] += env * phase * m.proximal[f];
      shape->distal[f] += env * phase * m.distal[f];
    }
  }
}

struct Scene {
  const DemoRig* rig;
  const Catalog* catalog;
};

// Colliders for one hand at a frame: table, head, the held/placed object, the other hand's palm.
std::vector<PlacedCollider> SceneColliders(const Scene& sc, const std::vector<Iso3>& g, int side,
                                           int object, const Iso3& object_pose) {
  const Catalog& c = *sc.catalog;
  std::vector<PlacedCollider> out;
  out.push_back(PlacedCollider::At(c.table.get(), Pose3(kTableCentre, kZUpToYUp)));
  out.push_back(PlacedCollider::At(c.head.get(), g[sc.rig->head] * c.head_offset));
  const int other = 1 - side;
  out.push_back(
      PlacedCollider::At(c.palm[other].get(), g[sc.rig->arms[other].hand] * c.palm_offset[other]));
  if (object >= 0) out.push_back(PlacedCollider::At(c.objects[object].geometry.get(), object_pose));
  return out;
}

Iso3 RestWrist(const DemoRig& rig, const std::vector<Iso3>& g, int side) {
  const double mx = side == 0 ? 1.0 : -1.0;
  const Vec3 shoulder = g[rig.arms[side].arm].translation();
  return Pose3(shoulder + Vec3(mx * 0.04, -0.50, 0.07),
               HandOrientation(side, Vec3(0, -1, 0.08), Vec3(-mx, 0, 0)));
}

// -------------------------------------------------------------------------------------------------
// Activities.

void PlanRest(const DemoRig& rig, Plan* plan, int side) {
  std::vector<Iso3> g;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g);
  plan->arms[side].keys = {{0, RestWrist(rig, g, side), false, Relaxed()},
                           {plan->duration, RestWrist(rig, g, side), false, Relaxed()}};
}

void PlanGrasp(const Scene& sc, Rng& rng, int object, int side, Plan* plan) {
  const DemoRig& rig = *sc.rig;
  const ObjectSpec& obj = sc.catalog->objects[object];
  const double mx = side == 0 ? 1.0 : -1.0, D = plan->duration;
  plan->lean = rng.Uniform(0.2, 0.32);
  std::vector<Iso3> g0;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g0);
  // Object on the counter in front of the hand's side, the approach direction and the grasp height.
  const Vec3 base(mx * rng.Uniform(0.10, 0.28), kTableTop, rng.Uniform(0.35, 0.41));
  const double phi = rng.Uniform(-0.35, 0.35);
  Vec3 n, f;  // palm normal (toward the object) and finger direction
  Vec3 palm_target;
  double yaw = rng.Uniform(-kPi, kPi);
  if (obj.ball) {
    n = Vec3(0, -1, 0);
    f = Vec3(-mx * std::sin(phi), 0, std::cos(phi));
    palm_target = base + Vec3(0, obj.height + 0.004, 0);
  } else {
    // Palm toward the object from the hand's outer side (a handshake-like side grasp), thumb up.
    n = Vec3(-mx * std::cos(phi), 0, std::sin(phi));
    f = side == 1 ? n.cross(Vec3::UnitY()) : Vec3::UnitY().cross(n);
    // High enough that the little-finger side of the hand stays above the counter.
    const double z =
        std::min(obj.height - 0.012, std::max(0.06, obj.height * rng.Uniform(0.35, 0.55)));
    if (obj.box) yaw = std::atan2(n.x(), n.z());  // a face toward the palm
    // The mug's handle (its local +x) on the far side, away from the approaching palm.
    if (obj.cls == "mug") yaw = std::atan2(-n.z(), n.x()) + rng.Uniform(-0.4, 0.4);
    const double r = obj.box ? obj.box_size.y() / 2 : obj.radius_at(z);
    palm_target = base + Vec3(0, z, 0) - n * (r + 0.004);
  }
  const Quat hand_q = HandOrientation(side, f, n);
  const Iso3 grasp = Pose3(palm_target - hand_q * PalmSkinPoint(side), hand_q);
  const Quat obj_q = Quat(Eigen::AngleAxisd(yaw, Vec3::UnitY())) * kZUpToYUp;
  Iso3 object_pose = Pose3(base, obj_q);
  if (obj.box) object_pose = Pose3(base, Quat(Eigen::AngleAxisd(yaw, Vec3::UnitY())) * kZUpToYUp);

  // Fingers close onto the object (and nothing else) at the grasp pose.
  const std::vector<PlacedCollider> at_grasp = {
      PlacedCollider::At(obj.geometry.get(), object_pose),
      PlacedCollider::At(sc.catalog->table.get(), Pose3(kTableCentre, kZUpToYUp))};
  HandShape pre = Open();
  const HandShape closed = CloseOnto(rig.hands[side], grasp, pre, Closed(), at_grasp, 0.0002);
  const Vec3 away = -n * 0.10 + Vec3(0, 0.04, 0);
  const Vec3 lift(rng.Uniform(-0.03, 0.03), rng.Uniform(0.08, 0.16), rng.Uniform(-0.03, 0.03));
  Vec3 move(mx * rng.Uniform(-0.06, 0.06), 0, rng.Uniform(-0.04, 0.02));
  const Iso3 placed = Pose3(grasp.translation() + move, Quat(grasp.linear()));
  ArmTrack& arm = plan->arms[side];
  const Iso3 rest = RestWrist(rig, g0, side);
  arm.keys = {
      {0, rest, false, Relaxed()},
      {0.26 * D, Pose3(grasp.translation() + away, Quat(grasp.linear())), false, pre},
      {0.38 * D, grasp, false, closed},
      {0.52 * D, Pose3(grasp.translation() + lift, Quat(grasp.linear())), false, closed},
      {0.66 * D, placed, false, closed},
      {0.74 * D, placed, false, pre},
      {0.84 * D, Pose3(placed.translation() + away, Quat(grasp.linear())), false, Relaxed()},
      {D, rest, false, Relaxed()}};
  plan->held = {object, side, 0.38 * D, 0.66 * D, object_pose, grasp.inverse() * object_pose};
  plan->contacts.push_back({side, obj.cls, 0.38 * D, 0.66 * D});
}

void PlanHead(const Scene& sc, Rng& rng, int side, bool scratch, Plan* plan) {
  const DemoRig& rig = *sc.rig;
  const double mx = side == 0 ? 1.0 : -1.0, D = plan->duration;
  std::vector<Iso3> g;
  const double t_contact = 0.3 * D;
  PoseGlobals(rig, BodyPose(rig, *plan, t_contact), &g);
  const Iso3 head = g[rig.head];
  const Vec3 radii(0.078, 0.105, 0.095);
  // A point on the side/top of the head (head frame), the palm facing it.
  const double up = rng.Uniform(0.35, 0.9), back = rng.Uniform(-0.3, 0.3);
  const Vec3 u = Vec3(mx, up, back).normalized();
  const Vec3 centre = sc.catalog->head_offset.translation();
  // The point of the ellipsoid in direction u from its centre, and the outward normal there.
  const Vec3 on_surface = u / Vec3(u.x() / radii.x(), u.y() / radii.y(), u.z() / radii.z()).norm();
  const Vec3 outward = on_surface.cwiseQuotient(radii.cwiseProduct(radii)).normalized();
  const Vec3 n = -outward;  // palm toward the head (head frame)
  Vec3 f = Vec3(0, 1, -0.4) - Vec3(0, 1, -0.4).dot(n) * n;
  f.normalize();
  const Quat hand_q = HandOrientation(side, f, n);
  const Vec3 palm_target = centre + on_surface + outward * 0.012;
  const Iso3 contact_local = Pose3(palm_target - hand_q * PalmSkinPoint(side), hand_q);
  const std::vector<PlacedCollider> at_head = {
      PlacedCollider::At(sc.catalog->head.get(), head * sc.catalog->head_offset)};
  // Back off the hand until the open hand is clear, then close the fingers onto the head.
  Iso3 hand_local = contact_local;
  for (int i = 0; i < 40; ++i) {
    double d = 0;
    for (int fi = 0; fi < 5; ++fi)
      d = std::max(d, FingerDepth(rig.hands[side], fi, head * hand_local, Open(), at_head));
    if (d <= 0.0002) break;
    hand_local.translation() += outward * 0.002;
  }
  HandShape closed_target = Closed();
  closed_target.proximal = {0.4, 0.7, 0.7, 0.7, 0.7};
  const HandShape closed =
      CloseOnto(rig.hands[side], head * hand_local, Open(), closed_target, at_head, 0.0002);
  ArmTrack& arm = plan->arms[side];
  std::vector<Iso3> g0;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g0);
  const Iso3 rest = RestWrist(rig, g0, side);
  Iso3 near = hand_local;
  near.translation() += outward * 0.07;
  arm.pole = Vec3(0, -1, 0.2);
  arm.keys = {{0, rest, false, Relaxed()},           {0.22 * D, near, true, Open()},
              {t_contact, hand_local, true, closed}, {0.72 * D, hand_local, true, closed},
              {0.8 * D, near, true, Open()},         {D, rest, false, Relaxed()}};
  plan->contacts.push_back({side, "head", t_contact, 0.72 * D});
  if (scratch) {
    arm.modulation.begin = t_contact;
    arm.modulation.end = 0.72 * D;
    arm.modulation.hz = rng.Uniform(2.5, 4.0);
    for (int fi = 1; fi < 5; ++fi) arm.modulation.distal[fi] = -rng.Uniform(0.2, 0.35);
    for (int fi = 1; fi < 5; ++fi) arm.modulation.proximal[fi] = -rng.Uniform(0.05, 0.15);
  }
}

void PlanTable(const Scene& sc, Rng& rng, int side, bool tap, Plan* plan) {
  const DemoRig& rig = *sc.rig;
  const double mx = side == 0 ? 1.0 : -1.0, D = plan->duration;
  plan->lean = rng.Uniform(0.15, 0.25);
  std::vector<Iso3> g0;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g0);
  const double phi = rng.Uniform(-0.4, 0.2) * mx;
  const Vec3 f(std::sin(phi) * -mx * 0.0 + std::sin(phi), 0, std::cos(phi));
  const Vec3 n(0, -1, 0);
  const Quat hand_q = HandOrientation(side, f, n);
  const Vec3 palm_point(mx * rng.Uniform(0.10, 0.30), kTableTop + rng.Uniform(0.012, 0.025),
                        rng.Uniform(0.28, 0.38));
  const Iso3 on_table = Pose3(palm_point - hand_q * PalmSkinPoint(side), hand_q);
  const std::vector<PlacedCollider> table = {
      PlacedCollider::At(sc.catalog->table.get(), Pose3(kTableCentre, kZUpToYUp))};
  HandShape flat = Open();  // fingers lift a little as the hand comes down onto the counter
  flat.proximal = {-0.1, -0.15, -0.15, -0.15, -0.15};
  flat.spread = {0, -0.2, 0, 0.1, 0.2};
  flat = OpenUntilClear(rig.hands[side], on_table, flat, flat, table, 0.0002);
  HandShape target = Relaxed();
  target.proximal = {0.2, 0.45, 0.45, 0.45, 0.45};
  target.distal = {0.3, 0.5, 0.5, 0.5, 0.5};
  const HandShape rest_shape = CloseOnto(rig.hands[side], on_table, flat, target, table, 0.0002);
  ArmTrack& arm = plan->arms[side];
  const Iso3 rest = RestWrist(rig, g0, side);
  Iso3 above = on_table;
  above.translation() += Vec3(0, 0.08, -0.03);
  arm.keys = {{0, rest, false, Relaxed()},
              {0.25 * D, above, false, flat},
              {0.35 * D, on_table, false, rest_shape},
              {0.75 * D, on_table, false, rest_shape},
              {0.83 * D, above, false, Relaxed()},
              {D, rest, false, Relaxed()}};
  plan->contacts.push_back({side, "table", 0.35 * D, 0.75 * D});
  if (tap) {
    arm.modulation.begin = 0.35 * D;
    arm.modulation.end = 0.75 * D;
    arm.modulation.hz = rng.Uniform(2.0, 3.5);
    const int finger = 1 + rng.Int(2);
    arm.modulation.proximal[finger] = -rng.Uniform(0.4, 0.6);
    arm.modulation.distal[finger] = -rng.Uniform(0.2, 0.4);
  }
}

void PlanClap(const Scene& sc, Rng& rng, Plan* plan) {
  const DemoRig& rig = *sc.rig;
  const double D = plan->duration;
  std::vector<Iso3> g0;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g0);
  const Vec3 centre(rng.Uniform(-0.03, 0.03), rng.Uniform(1.15, 1.3), rng.Uniform(0.30, 0.38));
  const Vec3 f = Vec3(0, 0.55, 1.0).normalized();
  HandShape shape = Relaxed();
  shape.proximal = {0.1, 0.1, 0.1, 0.1, 0.1};
  shape.distal = {0.1, 0.12, 0.12, 0.12, 0.12};
  shape.opposition = 0.2;
  auto wrists = [&](double sep, std::array<Iso3, 2>* w) {
    for (int s = 0; s < 2; ++s) {
      const double mx = s == 0 ? 1.0 : -1.0;
      const Vec3 n(-mx, 0, 0);
      const Quat q = HandOrientation(s, f, n);
      const Vec3 palm = centre + Vec3(mx * sep / 2, 0, 0);
      (*w)[s] = Pose3(palm - q * PalmSkinPoint(s), q);
    }
  };
  // Separation at contact: the smallest one at which neither hand's fingers enter the other's palm.
  auto depth = [&](double sep) {
    std::array<Iso3, 2> w;
    wrists(sep, &w);
    double d = 0;
    for (int s = 0; s < 2; ++s) {
      const int o = 1 - s;
      const std::vector<PlacedCollider> other = {
          PlacedCollider::At(sc.catalog->palm[o].get(), w[o] * sc.catalog->palm_offset[o])};
      for (int fi = 0; fi < 5; ++fi)
        d = std::max(d, FingerDepth(rig.hands[s], fi, w[s], shape, other));
    }
    return d;
  };
  double lo = 0.0, hi = 0.2;
  for (int i = 0; i < 20; ++i) {
    const double mid = 0.5 * (lo + hi);
    (depth(mid) > 0.0002 ? lo : hi) = mid;
  }
  const double contact = hi;
  std::array<Iso3, 2> open, shut;
  wrists(contact + 0.2, &open);
  wrists(contact, &shut);
  const double period = rng.Uniform(0.4, 0.6);
  for (int s = 0; s < 2; ++s) {
    ArmTrack& arm = plan->arms[s];
    const Iso3 rest = RestWrist(rig, g0, s);
    arm.pole = Vec3(s == 0 ? 1 : -1, -1, -0.3);
    HandShape loose = Relaxed();  // between claps the fingers relax; they straighten on contact
    loose.proximal = {0.25, 0.4, 0.45, 0.5, 0.55};
    loose.distal = {0.3, 0.35, 0.4, 0.45, 0.5};
    arm.keys = {{0, rest, false, Relaxed()}, {0.2 * D, open[s], false, loose}};
    double t = 0.2 * D + period / 2;
    while (t + period < 0.85 * D) {
      arm.keys.push_back({t, shut[s], false, shape});
      plan->contacts.push_back({s, s == 0 ? "right_palm" : "left_palm", t - 0.01, t + 0.01});
      arm.keys.push_back({t + period / 2, open[s], false, loose});
      t += period;
    }
    arm.keys.push_back({D, rest, false, Relaxed()});
  }
}

void PlanGesture(const Scene& sc, Rng& rng, int side, Plan* plan) {
  const DemoRig& rig = *sc.rig;
  const double mx = side == 0 ? 1.0 : -1.0, D = plan->duration;
  std::vector<Iso3> g0;
  PoseGlobals(rig, BodyPose(rig, *plan, 0), &g0);
  const std::array<HandShape, 6> library = [] {
    std::array<HandShape, 6> l;
    l[0] = Relaxed();
    l[1] = Open();
    l[2] = Closed();  // fist
    l[3] = Closed();  // point
    l[3].proximal[1] = 0.05, l[3].distal[1] = 0.05;
    l[4] = Closed();  // V
    l[4].proximal[1] = l[4].proximal[2] = 0.05, l[4].distal[1] = l[4].distal[2] = 0.05;
    l[4].spread[1] = -0.8, l[4].spread[2] = 0.5;
    l[5] = Relaxed();  // pinch
    l[5].proximal[1] = 0.55, l[5].distal[1] = 0.6, l[5].proximal[0] = 0.6, l[5].distal[0] = 0.5,
    l[5].opposition = 0.9;
    return l;
  }();
  ArmTrack& arm = plan->arms[side];
  const Iso3 rest = RestWrist(rig, g0, side);
  const Vec3 shoulder = g0[rig.arms[side].arm].translation();
  arm.keys = {{0, rest, false, Relaxed()}};
  const int n = 2 + rng.Int(4);
  for (int i = 0; i < n; ++i) {
    const double t = D * (0.15 + 0.7 * (i + rng.Uniform(0.2, 0.8)) / n);
    const Vec3 p = shoulder + Vec3(-mx * rng.Uniform(-0.12, 0.06), rng.Uniform(-0.18, 0.0),
                                   rng.Uniform(0.2, 0.36));
    const Vec3 f = Vec3(-mx * rng.Uniform(-0.3, 0.25), rng.Uniform(-0.1, 0.6), 1.0).normalized();
    const Vec3 palm =
        Vec3(-mx * rng.Uniform(0.3, 1.0), rng.Uniform(-1.0, 0.2), rng.Uniform(-0.3, 0.3));
    HandShape s = library[rng.Int(static_cast<int>(library.size()))];
    for (int fi = 0; fi < 5; ++fi) {
      s.proximal[fi] = std::clamp(s.proximal[fi] + rng.Uniform(-0.1, 0.1), -0.1, 1.0);
      s.distal[fi] = std::clamp(s.distal[fi] + rng.Uniform(-0.1, 0.1), -0.1, 1.0);
    }
    arm.keys.push_back({t, Pose3(p, HandOrientation(side, f, palm)), false, s});
  }
  arm.keys.push_back({D, rest, false, Relaxed()});
}

// Leaving and returning to the rest pose, the hand passes above the counter's edge: a via key lifts
// it (fingers hang below a resting wrist and would otherwise sweep through the counter).
void AddLiftVias(ArmTrack* arm) {
  auto& k = arm->keys;
  if (k.size() < 3) return;
  auto via = [](const ArmKey& rest, const ArmKey& next, double t) {
    ArmKey v = next;
    v.t = t;
    v.head_relative = false;
    Vec3 p =
        rest.wrist.translation() + 0.35 * (next.wrist.translation() - rest.wrist.translation());
    p.z() = std::min(rest.wrist.translation().z(), next.wrist.translation().z()) -
            0.02;  // close to the body
    p.y() = std::max(p.y() + 0.18, next.wrist.translation().y());
    v.wrist = Pose3(p, Quat(next.wrist.linear()));
    v.shape = HandShape::Lerp(rest.shape, next.shape, 0.5);
    return v;
  };
  if (!k[1].head_relative) {
    const ArmKey first = via(k[0], k[1], 0.5 * (k[0].t + k[1].t));
    k.insert(k.begin() + 1, first);
  }
  const size_t n = k.size();
  if (!k[n - 2].head_relative) {
    const ArmKey last = via(k[n - 1], k[n - 2], 0.5 * (k[n - 2].t + k[n - 1].t));
    k.insert(k.end() - 1, last);
  }
}

// -------------------------------------------------------------------------------------------------
// One take.

struct TakeResult {
  Motion body;
  std::optional<Motion> track;
  double max_penetration = 0;
};

Plan MakePlan(const Scene& sc, const SessionOptions& o, int index) {
  Rng rng(o.seed * 1000003ull + static_cast<uint64_t>(index));
  Plan plan;
  plan.index = index;
  plan.duration = rng.Uniform(o.min_duration_s, o.max_duration_s);
  plan.frames = std::max(2, static_cast<int>(std::lround(plan.duration * o.fps)));
  plan.duration = (plan.frames - 1) / o.fps;
  plan.sway_phase = rng.Uniform(0, 2 * kPi);
  plan.sway_amp = rng.Uniform(0.004, 0.012);
  // Activity mix: grasps of each class, head, counter, clap, gestures.
  const double u = rng.Uniform();
  const int side = rng.Uniform() < 0.65 ? 1 : 0;  // right-handed actor, mostly
  PlanRest(*sc.rig, &plan, 0);
  PlanRest(*sc.rig, &plan, 1);
  if (u < 0.55) {
    const int object = rng.Int(static_cast<int>(sc.catalog->objects.size()));
    plan.activity = "grasp_" + sc.catalog->objects[object].cls;
    PlanGrasp(sc, rng, object, side, &plan);
  } else if (u < 0.67) {
    const bool scratch = rng.Uniform() < 0.6;
    plan.activity = scratch ? "scratch_head" : "touch_head";
    PlanHead(sc, rng, side, scratch, &plan);
  } else if (u < 0.77) {
    const bool tap = rng.Uniform() < 0.6;
    plan.activity = tap ? "tap_table" : "rest_on_table";
    PlanTable(sc, rng, side, tap, &plan);
  } else if (u < 0.85) {
    plan.activity = "clap";
    PlanClap(sc, rng, &plan);
  } else {
    plan.activity = "gesture";
    PlanGesture(sc, rng, side, &plan);
    if (rng.Uniform() < 0.5) PlanGesture(sc, rng, 1 - side, &plan);
  }
  for (ArmTrack& arm : plan.arms) {
    if (arm.keys.size() > 2) AddLiftVias(&arm);
  }
  char name[64];
  std::snprintf(name, sizeof name, "%03d_%s", index, plan.activity.c_str());
  plan.name = name;
  return plan;
}

double Quantize(double v, double step) { return std::round(v / step) * step; }

TakeResult RunPlan(const Scene& sc, const Plan& plan, const SessionOptions& o) {
  const DemoRig& rig = *sc.rig;
  TakeResult r;
  r.body = Motion(rig.skeleton, 1.0 / o.fps,
                  Motion::ChannelMatrix::Zero(plan.frames, rig.skeleton.num_channels()));
  r.body.set_source_unit_scale(0.01);
  const Attachment& held = plan.held;
  if (held.object >= 0) {
    std::vector<Joint> joints(1);
    joints[0].name = sc.catalog->objects[held.object].cls;
    joints[0].channels = {ChannelType::kXposition, ChannelType::kYposition,
                          ChannelType::kZposition, ChannelType::kZrotation,
                          ChannelType::kXrotation, ChannelType::kYrotation};
    joints[0].end_site = Vec3::Zero();
    r.track = Motion(Skeleton(joints), 1.0 / o.fps, Motion::ChannelMatrix::Zero(plan.frames, 6));
    r.track->set_source_unit_scale(0.01);
  }
  std::vector<Iso3> g;
  Iso3 object_pose = held.initial;
  Iso3 placed = held.initial;
  for (int t = 0; t < plan.frames; ++t) {
    const double time = t / o.fps;
    Pose pose = BodyPose(rig, plan, time);
    PoseGlobals(rig, pose, &g);
    const Iso3 head = g[rig.head];
    std::array<HandShape, 2> shapes;
    std::array<Iso3, 2> wrists;
    for (int s = 0; s < 2; ++s) {
      Iso3& wrist = wrists[s];
      EvalArm(plan.arms[s], time, head, &wrist, &shapes[s]);
      SolveArm(rig, s, wrist, plan.arms[s].pole, &pose);  // a miss leaves the hand short
    }
    PoseGlobals(rig, pose, &g);
    if (held.object >= 0) {
      if (time >= held.grasp_t && time <= held.release_t) {
        object_pose = g[rig.arms[held.side].hand] * held.in_hand;
        placed = object_pose;
      } else if (time > held.release_t) {
        object_pose = placed;
      }
    }
    // Fingers: the keyed shape, opened where it would enter anything (approach, release,
    // modulation). Where even the open hand would enter something (an arm path grazing the counter,
    // two gesturing hands crossing), the hand backs off along the surface normal.
    for (int s = 0; s < 2; ++s) {
      HandShape safe;
      for (int attempt = 0;; ++attempt) {
        const Iso3 hand = g[rig.arms[s].hand];
        const std::vector<PlacedCollider> colliders =
            SceneColliders(sc, g, s, held.object, object_pose);
        safe = OpenUntilClear(rig.hands[s], hand, shapes[s], Open(), colliders, 0.0002);
        const WorldPenetration worst = HandPenetration(rig.hands[s], hand, safe, colliders);
        if (worst.depth <= 0.0002 || attempt == 4) break;
        wrists[s].translation() += worst.normal * (worst.depth + 0.001);
        SolveArm(rig, s, wrists[s], plan.arms[s].pole, &pose);
        PoseGlobals(rig, pose, &g);
        if (held.object >= 0 && held.side == s && time >= held.grasp_t && time <= held.release_t) {
          object_pose = g[rig.arms[held.side].hand] * held.in_hand;
          placed = object_pose;
        }
      }
      ApplyHandShape(rig, s, safe, &pose);
    }
    PoseGlobals(rig, pose, &g);
    for (int s = 0; s < 2; ++s) {
      // The ground-truth check, on the final pose.
      const std::vector<PlacedCollider> colliders =
          SceneColliders(sc, g, s, held.object, object_pose);
      const WorldPenetration worst = HandPenetrationOfPose(rig.hands[s], g, colliders);
      r.max_penetration = std::max(r.max_penetration, worst.depth);
    }
    WritePose(rig, pose, t, &r.body);
    if (r.track) {
      auto& ch = r.track->mutable_channels();
      for (int c = 0; c < 3; ++c) ch(t, c) = object_pose.translation()[c];
      r.track->SetLocalRotation(t, 0, Quat(object_pose.linear()));
    }
  }
  // Quantize what the files store (1e-4 cm, 1e-4°): smaller files, exactly reproducible.
  auto quantize = [](Motion* m) {
    const Skeleton& sk = m->skeleton();
    for (const Joint& j : sk.joints()) {
      for (size_t c = 0; c < j.channels.size(); ++c) {
        auto col = m->mutable_channels().col(j.first_channel + static_cast<int>(c));
        const bool rot = IsRotation(j.channels[c]);
        for (int t = 0; t < col.size(); ++t)
          col[t] = rot ? Quantize(col[t], 1e-4) : Quantize(col[t] / 0.01, 1e-4) * 0.01;
      }
    }
  };
  quantize(&r.body);
  if (r.track) quantize(&*r.track);
  return r;
}

json Transform(const Iso3& x) {
  const Quat q(x.linear());
  return {{"translation", {x.translation().x(), x.translation().y(), x.translation().z()}},
          {"rotation_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

json TakeJson(const Scene& sc, const Plan& plan, bool has_track) {
  const Catalog& c = *sc.catalog;
  json j = {
      {"$schema", "../../../schemas/take.schema.json"},
      {"name", plan.name},
      {"split", plan.eval ? "eval" : "train"},
      {"tags", {plan.activity}},
      {"description", "fingersynth demo capture (procedural)"},
      {"unit_scale", 0.01},
      {"motions", {{{"id", "body"}, {"file", plan.name + ".bvh"}}}},
      {"hands", {{{"side", "left"}, {"motion", "body"}}, {{"side", "right"}, {"motion", "body"}}}}};
  auto pose = [](json p, const Iso3& x) {
    const json t = Transform(x);
    for (auto& [k, v] : t.items()) p[k] = v;
    return p;
  };
  j["colliders"].push_back({{"name", "table"},
                            {"class", "table"},
                            {"mesh", "../meshes/table.obj"},
                            {"unit_scale", 1.0},
                            {"pose", pose({{"type", "static"}}, Pose3(kTableCentre, kZUpToYUp))}});
  j["colliders"].push_back(
      {{"name", "head"},
       {"class", "head"},
       {"mesh", "../meshes/head.obj"},
       {"unit_scale", 1.0},
       {"pose", pose({{"type", "joint"}, {"motion", "body"}, {"joint", "mixamorig:Head"}},
                     c.head_offset)}});
  for (int s = 0; s < 2; ++s) {
    j["colliders"].push_back(
        {{"name", s == 0 ? "left_palm" : "right_palm"},
         {"class", "hand"},
         {"mesh", s == 0 ? "../meshes/palm_left.obj" : "../meshes/palm_right.obj"},
         {"unit_scale", 1.0},
         {"pose", pose({{"type", "joint"},
                        {"motion", "body"},
                        {"joint", s == 0 ? "mixamorig:LeftHand" : "mixamorig:RightHand"}},
                       c.palm_offset[s])}});
  }
  json contacts = json::array();
  for (const Plan::Contact& k : plan.contacts) {
    contacts.push_back({{"hand", k.side == 0 ? "left" : "right"},
                        {"collider", k.collider},
                        {"begin_s", k.begin},
                        {"end_s", k.end}});
  }
  j["annotations"] = {{"contacts", contacts}};
  if (has_track) {
    const ObjectSpec& obj = c.objects[plan.held.object];
    j["colliders"].push_back(
        {{"name", obj.cls},
         {"class", obj.cls},
         {"mesh", "../meshes/" + obj.file},
         {"unit_scale", 1.0},
         {"pose", {{"type", "track"}, {"file", plan.name + "_" + obj.cls + ".bvh"}}}});
  }
  return j;
}

}  // namespace

absl::Status SessionOptions::Validate() const {
  if (takes < 1 || takes > 100000)
    return absl::InvalidArgumentError("takes must be in [1, 100000]");
  if (!(eval_fraction >= 0 && eval_fraction < 1))
    return absl::InvalidArgumentError("eval_fraction must be in [0, 1)");
  if (!(min_duration_s >= 1 && max_duration_s >= min_duration_s && max_duration_s <= 600)) {
    return absl::InvalidArgumentError(
        "durations: need 1 ≤ min_duration_s ≤ max_duration_s ≤ 600 seconds");
  }
  if (!(fps >= 10 && fps <= 1000)) return absl::InvalidArgumentError("fps must be in [10, 1000]");
  if (threads < 1 || threads > 256)
    return absl::InvalidArgumentError("threads must be in [1, 256]");
  if (!(penetration_tolerance_m > 0))
    return absl::InvalidArgumentError("penetration_tolerance_m must be > 0");
  return absl::OkStatus();
}

absl::StatusOr<SessionSummary> GenerateSession(const std::string& out_dir, const SessionOptions& o,
                                               const std::function<void(int, int)>& progress) {
  FS_RETURN_IF_ERROR(o.Validate());
  const DemoRig rig = MakeDemoRig();
  FS_ASSIGN_OR_RETURN(const Catalog catalog, MakeCatalog());
  const Scene sc{&rig, &catalog};
  std::error_code ec;
  for (const char* sub : {"meshes", "takes"}) {
    std::filesystem::create_directories(std::filesystem::path(out_dir) / sub, ec);
    if (ec)
      return absl::InternalError(
          absl::StrCat(out_dir, "/", sub, ": cannot create: ", ec.message()));
  }
  for (const auto& [name, mesh] : catalog.files) {
    FS_RETURN_IF_ERROR(WriteObj(mesh, (std::filesystem::path(out_dir) / "meshes" / name).string(),
                                1.0, "fingersynth demo capture collider (metres)"));
  }
  // Plans first (cheap, sequential), then the takes in parallel.
  std::vector<Plan> plans;
  for (int i = 0; i < o.takes; ++i) plans.push_back(MakePlan(sc, o, i));
  // Evaluation split: every k-th take, so that every activity appears in both.
  const int eval_every =
      o.eval_fraction > 0 ? std::max(1, static_cast<int>(std::lround(1.0 / o.eval_fraction))) : 0;
  SessionSummary summary;
  for (Plan& p : plans) {
    p.eval = eval_every > 0 && p.index % eval_every == eval_every - 1;
    summary.eval_takes += p.eval;
  }
  std::atomic<int> next{0}, done{0};
  std::mutex mu;
  absl::Status first_error;
  std::vector<double> penetration(plans.size(), 0);
  std::vector<long> frames(plans.size(), 0);
  auto worker = [&]() {
    for (int i = next++; i < static_cast<int>(plans.size()); i = next++) {
      const Plan& plan = plans[i];
      TakeResult r = RunPlan(sc, plan, o);
      const std::filesystem::path dir = std::filesystem::path(out_dir) / "takes";
      absl::Status s = WriteBvh(r.body, (dir / (plan.name + ".bvh")).string());
      if (s.ok() && r.track) {
        s = WriteBvh(
            *r.track,
            (dir / (plan.name + "_" + catalog.objects[plan.held.object].cls + ".bvh")).string());
      }
      if (s.ok()) {
        s = WriteFileAtomically((dir / (plan.name + ".take.json")).string(),
                                TakeJson(sc, plan, r.track.has_value()).dump(2) + "\n");
      }
      penetration[i] = r.max_penetration;
      frames[i] = plan.frames;
      std::lock_guard<std::mutex> lock(mu);
      if (!s.ok() && first_error.ok()) first_error = s;
      const int d = ++done;
      if (progress) progress(d, static_cast<int>(plans.size()));
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::min(o.threads, o.takes); ++t) pool.emplace_back(worker);
  for (auto& th : pool) th.join();
  FS_RETURN_IF_ERROR(first_error);
  json manifest = {
      {"$schema", "../../schemas/manifest.schema.json"},
      {"name", "democap"},
      {"description", "fingersynth demo capture: procedural stand-in for a finger mocap database"},
      {"generator", {{"seed", o.seed}, {"takes", o.takes}, {"fps", o.fps}}}};
  for (const Plan& p : plans) {
    manifest["takes"].push_back(
        {{"file", "takes/" + p.name + ".take.json"}, {"split", p.eval ? "eval" : "train"}});
  }
  std::map<std::string, std::string> canonical;
  for (const ObjectSpec& obj : catalog.objects) {
    if (!canonical.count(obj.cls)) canonical[obj.cls] = "meshes/" + obj.file;
  }
  canonical["table"] = "meshes/table.obj";
  canonical["head"] = "meshes/head.obj";
  canonical["hand"] = "meshes/palm_right.obj";
  for (const auto& [cls, mesh] : canonical)
    manifest["classes"][cls] = {{"mesh", mesh}, {"unit_scale", 1.0}};
  FS_RETURN_IF_ERROR(WriteFileAtomically(
      (std::filesystem::path(out_dir) / "manifest.json").string(), manifest.dump(2) + "\n"));
  summary.takes = o.takes;
  for (size_t i = 0; i < plans.size(); ++i) {
    summary.frames += frames[i];
    summary.max_penetration_m = std::max(summary.max_penetration_m, penetration[i]);
    summary.penetration_by_take.emplace_back(plans[i].name, penetration[i]);
  }
  return summary;
}

}  // namespace fingersynth::democap
