// Core benchmarks, each against a baseline measured in the same run (these machines are noisy):
// - signed distance through the AABB tree vs. a brute-force scan of every triangle;
// - capsule penetration (what correction and segmentation call) vs. one point query, and the same
//   against an analytic sphere (core/analytic_geometry.h) vs. its 20k-triangle mesh;
// - FABRIK finger IK solve;
// - BVH parsing vs. merely reading the file's bytes;
// - correcting one hand pose against the ManipNet cup;
// - retargeting one frame between two real rigs: directions only (the baseline), then with the
//   fingertip pass at 0 and 3 IK restarts.
// Run: build/bench/core_benchmark --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "core/analytic_geometry.h"
#include "core/bvh.h"
#include "core/correction.h"
#include "core/file_io.h"
#include "core/geometry.h"
#include "core/graft.h"
#include "core/retarget.h"
#include "core/take.h"
#include "core/triangle_bvh.h"
#include "democap/rig.h"
#include "democap/shapes.h"

namespace fingersynth {
namespace {

std::string Data(const std::string& rel) {
  const char* env = std::getenv("FINGERSYNTH_DATA_DIR");
  return std::string(env && *env ? env : FINGERSYNTH_DATA_DIR) + "/" + rel;
}

// The YCB mustard bottle (15.7k triangles) when the real data is there, else a 20k-triangle
// icosphere.
const MeshGeometry& Bottle() {
  static const std::shared_ptr<const MeshGeometry> g = [] {
    auto mesh = LoadMesh(Data("ycb/YcbMustardBottle/mesh.obj"));
    if (!mesh.ok()) mesh = democap::Sphere(0.05, 5);
    return *MeshGeometry::Build(*std::move(mesh));
  }();
  return *g;
}

std::vector<Vec3> QueryPoints(const MeshGeometry& g, int n) {
  std::mt19937 rng(1);
  const Eigen::AlignedBox3d box = g.bounds();
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<Vec3> p(n);
  for (Vec3& x : p) {
    for (int k = 0; k < 3; ++k) x[k] = box.min()[k] - 0.02 + u(rng) * (box.sizes()[k] + 0.04);
  }
  return p;
}

// Exact point-triangle distance (Ericson, Real-Time Collision Detection 5.1.5), the brute-force
// baseline.
double PointTriangleDistance(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
  const Vec3 ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0 && d2 <= 0) return ap.norm();
  const Vec3 bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0 && d4 <= d3) return bp.norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0 && d1 >= 0 && d3 <= 0) return (p - (a + ab * (d1 / (d1 - d3)))).norm();
  const Vec3 cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0 && d5 <= d6) return cp.norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0 && d2 >= 0 && d6 <= 0) return (p - (a + ac * (d2 / (d2 - d6)))).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0 && (d4 - d3) >= 0 && (d5 - d6) >= 0) {
    return (p - (b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6))))).norm();
  }
  const double denom = 1 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

void BM_DistanceBruteForce(benchmark::State& state) {
  const MeshGeometry& g = Bottle();
  const auto pts = QueryPoints(g, 64);
  const TriangleMesh& m = g.mesh();
  size_t i = 0;
  for (auto _ : state) {
    const Vec3& p = pts[i++ % pts.size()];
    double best = 1e300;
    for (const auto& f : m.faces)
      best = std::min(
          best, PointTriangleDistance(p, m.vertices[f[0]], m.vertices[f[1]], m.vertices[f[2]]));
    benchmark::DoNotOptimize(best);
  }
  state.counters["triangles"] = static_cast<double>(m.faces.size());
}
BENCHMARK(BM_DistanceBruteForce);

void BM_SignedDistanceTree(benchmark::State& state) {
  const MeshGeometry& g = Bottle();
  const auto pts = QueryPoints(g, 4096);
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(g.SignedDistance(pts[i++ % pts.size()]));
}
BENCHMARK(BM_SignedDistanceTree);

// Closest point only (no inside test) through the BVH, at points within 1 cm of the surface (what
// capsule correction asks): arg 0 the mustard bottle, arg 1 the ManipNet mug.
void BM_ClosestNearSurface(benchmark::State& state) {
  static const std::shared_ptr<const MeshGeometry> mug = [] {
    auto mesh = LoadMesh(Data("manipnet/meshes/mug1.obj"));
    if (!mesh.ok()) mesh = democap::Sphere(0.05, 5);
    return *MeshGeometry::Build(*std::move(mesh));
  }();
  const MeshGeometry& g = state.range(0) == 0 ? Bottle() : *mug;
  const TriangleBvh bvh(g.mesh().vertices, g.mesh().faces);
  std::vector<Vec3> near;
  std::mt19937 rng(2);
  std::uniform_real_distribution<double> u(-0.01, 0.01);
  for (const Vec3& p : QueryPoints(g, 1024)) {
    const SurfacePoint s = g.Query(p);
    near.push_back(s.closest + Vec3(u(rng), u(rng), u(rng)));
  }
  size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(bvh.Closest(near[i++ % near.size()]).face);
  state.counters["triangles"] = static_cast<double>(g.mesh().faces.size());
}
BENCHMARK(BM_ClosestNearSurface)->Arg(0)->Arg(1);

// Building a MeshGeometry for the ManipNet mug on one thread: the trees only (arg 0, the baseline)
// and with the distance grid at the synthesis default of 2 mm (arg 1), which is what loading a take
// with that mesh costs.
void BM_MeshGeometryBuild(benchmark::State& state) {
  auto mesh = LoadMesh(Data("manipnet/meshes/mug1.obj"));
  if (!mesh.ok()) mesh = democap::Sphere(0.05, 5);
  GeometryOptions options;
  options.distance_grid = state.range(0) == 1;
  options.grid.threads = 1;
  long points = 0;
  for (auto _ : state) {
    auto g = MeshGeometry::Build(*mesh, options);
    if (g.ok() && (*g)->grid() != nullptr) points = (*g)->grid()->num_points();
    benchmark::DoNotOptimize(g);
  }
  state.counters["grid_points"] = static_cast<double>(points);
}
BENCHMARK(BM_MeshGeometryBuild)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_CapsuleNearSurface(benchmark::State& state) {
  const MeshGeometry& g = Bottle();
  const auto pts = QueryPoints(g, 1024);
  std::vector<std::pair<Vec3, Vec3>> caps;
  for (const Vec3& p : pts) {
    const SurfacePoint s = g.Query(p);
    caps.push_back({s.closest + s.normal * 0.005,
                    s.closest + s.normal * 0.005 + s.normal.unitOrthogonal() * 0.03});
  }
  size_t i = 0;
  for (auto _ : state) {
    const auto& c = caps[i++ % caps.size()];
    benchmark::DoNotOptimize(g.Capsule(c.first, c.second, 0.008).depth);
  }
}
BENCHMARK(BM_CapsuleNearSurface);

// Capsules 5 mm off a 5 cm sphere, queried through the ColliderGeometry interface as correction
// does: the analytic sphere (arg 0) vs. a 20k-triangle icosphere mesh of it (arg 1).
void BM_CapsuleSphere(benchmark::State& state) {
  static const std::shared_ptr<const ColliderGeometry> analytic = *SphereGeometry::Build(0.05);
  static const std::shared_ptr<const ColliderGeometry> mesh =
      *MeshGeometry::Build(*democap::Sphere(0.05, 5));
  const ColliderGeometry& g = state.range(0) == 0 ? *analytic : *mesh;
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0, 1);
  std::vector<std::pair<Vec3, Vec3>> caps;
  for (int k = 0; k < 1024; ++k) {
    const Vec3 dir = Vec3(n(rng), n(rng), n(rng)).normalized();
    const Vec3 a = dir * 0.055;
    caps.push_back({a, a + dir.unitOrthogonal() * 0.03});
  }
  size_t i = 0;
  for (auto _ : state) {
    const auto& c = caps[i++ % caps.size()];
    benchmark::DoNotOptimize(g.Capsule(c.first, c.second, 0.008).depth);
  }
}
BENCHMARK(BM_CapsuleSphere)->Arg(0)->Arg(1);

void BM_FingerIk(benchmark::State& state) {
  static const democap::DemoRig rig = democap::MakeDemoRig();
  const FingerChainModel& chain = rig.hands[1].chain(1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<std::vector<Quat>> poses, starts;
  std::vector<Vec3> targets;
  for (int k = 0; k < 256; ++k) {
    std::vector<Quat> q(3), s(3);
    for (int j = 0; j < 3; ++j) {
      const JointLimit& l = chain.limits[j];
      q[j] = ComposeFromLimit(l, {l.flex_min + u(rng) * (l.flex_max - l.flex_min), 0, 0});
      s[j] = ComposeFromLimit(l, {l.flex_min + u(rng) * (l.flex_max - l.flex_min), 0, 0});
    }
    targets.push_back(ChainPositions(chain, Iso3::Identity(), q).back());
    starts.push_back(s);
  }
  size_t i = 0;
  for (auto _ : state) {
    const size_t k = i++ % targets.size();
    benchmark::DoNotOptimize(
        SolveFingerIk(chain, Iso3::Identity(), starts[k], targets[k]).residual_m);
  }
}
BENCHMARK(BM_FingerIk);

void BM_ReadFileBytes(benchmark::State& state) {
  const std::string path = Data("manipnet/cyl_med3/leftHand.bvh");
  if (!std::filesystem::exists(path)) return state.SkipWithError("real data missing");
  for (auto _ : state) benchmark::DoNotOptimize(ReadTextFile(path)->size());
  state.SetBytesProcessed(state.iterations() *
                          static_cast<int64_t>(std::filesystem::file_size(path)));
}
BENCHMARK(BM_ReadFileBytes)->Unit(benchmark::kMillisecond);

void BM_ReadBvh(benchmark::State& state) {
  const std::string path = Data("manipnet/cyl_med3/leftHand.bvh");
  if (!std::filesystem::exists(path)) return state.SkipWithError("real data missing");
  for (auto _ : state) benchmark::DoNotOptimize(ReadBvh(path, {.unit_scale = 0.1})->num_frames());
  state.SetBytesProcessed(state.iterations() *
                          static_cast<int64_t>(std::filesystem::file_size(path)));
}
BENCHMARK(BM_ReadBvh)->Unit(benchmark::kMillisecond);

void BM_CorrectHandPoseCup1(benchmark::State& state) {
  static const auto take =
      LoadTake(std::string(FINGERSYNTH_SOURCE_DIR) + "/examples/manipnet/cup1.take.json");
  if (!take.ok()) return state.SkipWithError("real data missing");
  const TakeHand& h = take->hands[1];
  static const HandModel model = *HandModel::Build(take->motion_of(h).skeleton(), h.resolved);
  std::vector<Iso3> g;
  int t = 0;
  for (auto _ : state) {
    const int frame = (t++ * 7) % take->num_frames();
    take->motion_of(h).GlobalTransforms(frame, &g);
    const auto colliders = PlaceColliders(*take, 1, frame);
    benchmark::DoNotOptimize(
        CorrectHandPose(model, take->motion_of(h), frame, g, colliders).depth_after);
  }
}
BENCHMARK(BM_CorrectHandPoseCup1);

// ManipNet's captured right hand (mirrored: shaped as a left hand; a 4-joint thumb) carried onto
// the demo rig's left hand (3-joint chains) grafted under its wrist at its own size and frame, as
// synthesis carries a result the other way. Arg 0: directions only; 1 and 2: with the fingertip
// pass at 0 and 3 IK restarts (RetargetOptions::ik.max_restarts).
void BM_RetargetFrame(benchmark::State& state) {
  struct Setup {
    Motion source, target;
    HandModel source_model, target_model;
  };
  static const std::shared_ptr<const Setup> s = []() -> std::shared_ptr<const Setup> {
    auto m = ReadBvh(Data("manipnet/cup1/rightHand.bvh"), {.unit_scale = 0.1});
    if (!m.ok()) return nullptr;
    const Motion source = m->Slice(0, 600);
    const ResolvedHand hand =
        *ResolveTakeHand(*DetectHandMap(source.skeleton(), Side::kRight), source);
    const democap::DemoRig demo = democap::MakeDemoRig();
    const HandRig rig = RigOf(demo.skeleton, *ResolveHandMap(demo.hand_maps[0], demo.skeleton));
    const HandGeometry g = *MeasureHand(source.skeleton(), hand);
    GraftOptions o;
    o.hand_length_m = g.length_m;
    o.long_axis = g.long_axis;
    o.palm_normal = g.palm_normal;
    GraftResult grafted = *GraftHand(source, source.skeleton().joint(hand.wrist).name, rig, o);
    const ResolvedHand target = *ResolveHandMap(grafted.map, grafted.motion.skeleton());
    return std::make_shared<const Setup>(
        Setup{source, grafted.motion, *HandModel::Build(source.skeleton(), hand),
              *HandModel::Build(grafted.motion.skeleton(), target)});
  }();
  if (!s) return state.SkipWithError("real data missing");
  RetargetOptions o;
  o.tip_weight = state.range(0) == 0 ? 0.0 : 1.0;
  o.ik.max_restarts = state.range(0) == 2 ? 3 : 0;
  const HandRetarget r = *HandRetarget::Create(&s->source_model, &s->target_model, o);
  std::vector<Iso3> gs, gt;
  std::vector<Quat> out;
  RetargetStats stats;
  int t = 0;
  for (auto _ : state) {
    const int frame = t++ % s->source.num_frames();
    s->source.GlobalTransforms(frame, &gs);
    s->target.GlobalTransforms(frame, &gt);
    r.TransferFrame(gs, gt, &out, &stats);
    benchmark::DoNotOptimize(out.data());
  }
  state.counters["tip_solves_per_frame"] =
      benchmark::Counter(static_cast<double>(stats.tip_solves) / state.iterations());
  state.counters["mean_tip_gap_mm"] =
      benchmark::Counter(1e3 * stats.mean_tip_gap_m / std::max(1, stats.finger_frames));
}
BENCHMARK(BM_RetargetFrame)->Arg(0)->Arg(1)->Arg(2);

}  // namespace
}  // namespace fingersynth

BENCHMARK_MAIN();
