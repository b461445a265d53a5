#include "ingest/build.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <ctime>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "core/contact.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/progress.h"

namespace fingersynth::ingest {

namespace {

using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

void PutQuat(const Quat& q, float* out) {
  out[0] = static_cast<float>(q.w());
  out[1] = static_cast<float>(q.x());
  out[2] = static_cast<float>(q.y());
  out[3] = static_cast<float>(q.z());
}

struct ClassGeometry {
  std::shared_ptr<const MeshGeometry> geometry;
  Vec3 centre = Vec3::Zero();
};

// Everything one take contributes, per hand side (0 = left, 1 = right).
struct HandResult {
  bool present = false;
  std::string wrist;
  std::vector<std::string> joints;
  std::array<int, kNumFingers> chain_lengths = {};
  std::vector<float> rest_offsets;
  std::vector<Segment> segments;
  std::vector<int> segment_class;  // catalog index per segment (-1 free)
  std::vector<float> rotations, wrist_position, wrist_rotation;  // per frame
  std::vector<float> tip_clearance;                              // per frame × 5
  std::vector<float> contact_sensors;                            // per frame × sensors
  int num_contact_sensors = 0;
  std::vector<float> raw_features;  // per segment
  int variant_rows = 0;
  std::vector<DbVariant> variants;  // per class
};

struct TakeResult {
  DbTake take;
  std::array<HandResult, 2> hands;
  StageTimes times;
  TakeSummary summary;
};

// Corrected variants of one interaction segment against every class, appended to `hand`.
void CorrectSegment(const Take& take, int h, const HandModel& model, const Segment& seg,
                    const std::vector<ClassGeometry>& classes, const BuildParams& params,
                    HandResult* hand) {
  const Motion& motion = take.motion_of(take.hands[h]);
  const int len = seg.length();
  const int num_joints = static_cast<int>(hand->joints.size());
  std::vector<Iso3> globals;
  // Frames corrected exactly: every stride-th and the last.
  std::vector<int> exact;
  for (int i = 0; i < len; i += params.variant_stride) exact.push_back(i);
  if (exact.back() != len - 1) exact.push_back(len - 1);
  for (size_t k = 0; k < classes.size(); ++k) {
    DbVariant& var = hand->variants[k];
    const size_t row0 = var.change.size();
    var.rotations.resize((row0 + len) * num_joints * 4);
    var.change.resize(row0 + len);
    var.depth_before.resize(row0 + len);
    var.depth_after.resize(row0 + len);
    // Per exact frame: the correction delta per joint (R⁻¹ R*), for interpolation.
    std::vector<std::vector<Quat>> delta(len);
    for (int i : exact) {
      const int t = seg.begin + i;
      motion.GlobalTransforms(t, &globals);
      const Iso3 ref =
          SegmentReferenceFrame(take, h, seg.collider, seg.begin, t, params.features.up_axis);
      Iso3 pose = ref;
      pose.translate(-classes[k].centre);
      const PlacedCollider placed = PlacedCollider::At(classes[k].geometry.get(), pose);
      const HandCorrection hc =
          CorrectHandPose(model, motion, t, globals, {&placed, 1}, params.correction);
      var.change[row0 + i] = static_cast<float>(hc.magnitude);
      var.depth_before[row0 + i] = static_cast<float>(hc.depth_before);
      var.depth_after[row0 + i] = static_cast<float>(hc.depth_after);
      int j = 0;
      delta[i].resize(num_joints);
      for (int f = 0; f < kNumFingers; ++f) {
        const std::vector<int>& chain = model.joints(f);
        for (size_t c = 0; c < chain.size(); ++c, ++j) {
          const Quat& r_star = hc.fingers[f].rotations[c];
          PutQuat(r_star, &var.rotations[((row0 + i) * num_joints + j) * 4]);
          delta[i][j] = motion.LocalRotation(t, chain[c]).conjugate() * r_star;
        }
      }
    }
    // Frames in between: the correction delta interpolated from the neighbouring exact frames.
    for (size_t e = 0; e + 1 < exact.size(); ++e) {
      const int a = exact[e], b = exact[e + 1];
      for (int i = a + 1; i < b; ++i) {
        const int t = seg.begin + i;
        const double u = static_cast<double>(i - a) / (b - a);
        Motion scratch = motion.Slice(t, t + 1);
        double change = 0;
        int j = 0;
        for (int f = 0; f < kNumFingers; ++f) {
          const std::vector<int>& chain = model.joints(f);
          for (size_t c = 0; c < chain.size(); ++c, ++j) {
            const Quat r = motion.LocalRotation(t, chain[c]);
            const Quat r_star = (r * delta[a][j].slerp(u, delta[b][j])).normalized();
            PutQuat(r_star, &var.rotations[((row0 + i) * num_joints + j) * 4]);
            scratch.SetLocalRotation(0, chain[c], r_star);
            change += RotationDifferenceNorm(r_star, r);
          }
        }
        const Iso3 ref =
            SegmentReferenceFrame(take, h, seg.collider, seg.begin, t, params.features.up_axis);
        Iso3 pose = ref;
        pose.translate(-classes[k].centre);
        const PlacedCollider placed = PlacedCollider::At(classes[k].geometry.get(), pose);
        motion.GlobalTransforms(t, &globals);
        var.depth_before[row0 + i] =
            static_cast<float>(PosePenetration(model, globals, {&placed, 1}, params.correction));
        scratch.GlobalTransforms(0, &globals);
        var.depth_after[row0 + i] =
            static_cast<float>(PosePenetration(model, globals, {&placed, 1}, params.correction));
        var.change[row0 + i] = static_cast<float>(change);
      }
    }
  }
  hand->variant_rows += len;
}

struct LoadedTake {
  std::unique_ptr<Take> take;
  std::vector<HandModel> models;
  double seconds = 0;
};

// Loads a take and builds its hand models; checks what can be checked before the expensive work.
absl::StatusOr<LoadedTake> LoadForBuild(const Manifest& manifest, const ManifestTake& mt,
                                        MeshCache* mesh_cache) {
  const auto t0 = Clock::now();
  TakeLoadOptions load_options;
  load_options.mesh_cache = mesh_cache;
  absl::StatusOr<Take> loaded = LoadManifestTake(manifest, mt, load_options);
  if (!loaded.ok()) return loaded.status();
  LoadedTake out;
  out.take = std::make_unique<Take>(*std::move(loaded));
  const Take& take = *out.take;
  if (take.num_frames() < 2) {
    return absl::InvalidArgumentError(mt.name + ": a take needs at least 2 frames");
  }
  if (take.hands.empty()) {
    return absl::InvalidArgumentError(mt.name + ": the take has no hands");
  }
  bool sides[2] = {false, false};
  for (const TakeHand& th : take.hands) {
    const int side = th.side == Side::kLeft ? 0 : 1;
    if (sides[side]) {
      return absl::InvalidArgumentError(
          absl::StrCat(mt.name, ": two ", SideName(th.side), " hands"));
    }
    sides[side] = true;
    FS_ASSIGN_OR_RETURN(HandModel model,
                        WithContext(HandModel::Build(take.motion_of(th).skeleton(), th.resolved,
                                                     manifest.build.hand_model),
                                    absl::StrCat(mt.name, ": ", SideName(th.side), " hand")));
    out.models.push_back(std::move(model));
  }
  for (const Collider& c : take.colliders) {
    if (manifest.FindClass(c.class_name) < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(mt.name, ": collider \"", c.name, "\" has class \"", c.class_name,
                       "\", which is not in the manifest's class catalog"));
    }
  }
  out.seconds = Since(t0);
  return out;
}

std::array<int, kNumFingers> ChainLengths(const TakeHand& th) {
  std::array<int, kNumFingers> out{};
  for (int f = 0; f < kNumFingers; ++f) out[f] = static_cast<int>(th.resolved.fingers[f].size());
  return out;
}

std::string ChainText(const std::array<int, kNumFingers>& a) {
  return absl::StrCat("[", a[0], ",", a[1], ",", a[2], ",", a[3], ",", a[4], "]");
}

// Processes hand `only_hand` (an index into take.hands) of a loaded take; the result holds that
// hand only (TakeResults of one take's hands are merged by MergeHands).
absl::StatusOr<TakeResult> ProcessTake(const Manifest& manifest, const ManifestTake& mt,
                                       const LoadedTake& loaded,
                                       const std::vector<ClassGeometry>& classes, int only_hand) {
  const BuildParams& params = manifest.build;
  TakeResult out;
  const Take& take = *loaded.take;
  const std::vector<HandModel>& models = loaded.models;
  out.take = {take.name, mt.file.empty() ? mt.name : mt.file, take.num_frames(), take.frame_time()};
  out.times.load = only_hand == 0 ? loaded.seconds : 0.0;
  auto t0 = Clock::now();

  for (size_t h = 0; h < take.hands.size(); ++h) {
    if (static_cast<int>(h) != only_hand) continue;
    const TakeHand& th = take.hands[h];
    const int side = th.side == Side::kLeft ? 0 : 1;
    HandResult& hand = out.hands[side];
    hand.present = true;
    const Motion& motion = take.motion_of(th);
    const Skeleton& skel = motion.skeleton();
    hand.wrist = skel.joint(th.resolved.wrist).name;
    for (int f = 0; f < kNumFingers; ++f) {
      hand.chain_lengths[f] = static_cast<int>(th.resolved.fingers[f].size());
      for (int j : th.resolved.fingers[f]) {
        hand.joints.push_back(skel.joint(j).name);
        for (int d = 0; d < 3; ++d)
          hand.rest_offsets.push_back(static_cast<float>(skel.joint(j).offset[d]));
      }
    }
    const int num_joints = static_cast<int>(hand.joints.size());

    // Segmentation.
    t0 = Clock::now();
    FS_ASSIGN_OR_RETURN(
        hand.segments,
        WithContext(SegmentHand(take, static_cast<int>(h), models[h], params.segmentation),
                    absl::StrCat(mt.name, ": ", SideName(th.side), " hand")));
    for (const Segment& s : hand.segments) {
      hand.segment_class.push_back(
          s.interaction() ? manifest.FindClass(take.colliders[s.collider].class_name) : -1);
    }
    out.times.segment += Since(t0);

    // Per-frame finger rotations and wrist trajectories in the segments' reference frames.
    t0 = Clock::now();
    const int frames = take.num_frames();
    hand.rotations.resize(static_cast<size_t>(frames) * num_joints * 4);
    for (int t = 0; t < frames; ++t) {
      int j = 0;
      for (int f = 0; f < kNumFingers; ++f) {
        for (int joint : th.resolved.fingers[f]) {
          PutQuat(motion.LocalRotation(t, joint),
                  &hand.rotations[(static_cast<size_t>(t) * num_joints + j++) * 4]);
        }
      }
    }
    // The captured fingertips' clearance to the take's own colliders (contact transfer's truth).
    // And its contact sensors (core/contact.h) against the same colliders.
    hand.tip_clearance.resize(static_cast<size_t>(frames) * kNumFingers);
    const std::vector<Vec3> sensor_points =
        ContactSensorPoints(models[h], skel, params.contact_sensors);
    hand.num_contact_sensors = static_cast<int>(sensor_points.size());
    hand.contact_sensors.resize(static_cast<size_t>(frames) * sensor_points.size());
    {
      std::vector<Iso3> globals;
      std::vector<PlacedCollider> placed;
      for (int t = 0; t < frames; ++t) {
        PlaceColliders(take, static_cast<int>(h), t, &placed);
        motion.GlobalTransforms(t, &globals);
        MeasureContactSensors(sensor_points, globals[th.resolved.wrist], placed,
                              params.contact_sensors,
                              &hand.contact_sensors[static_cast<size_t>(t) * sensor_points.size()]);
        const std::array<double, kNumFingers> c =
            TipClearances(models[h], globals, placed, kTipClearanceCap);
        for (int f = 0; f < kNumFingers; ++f) {
          hand.tip_clearance[static_cast<size_t>(t) * kNumFingers + f] = static_cast<float>(
              std::clamp(c[f], -double{kTipClearanceCap}, double{kTipClearanceCap}));
        }
      }
    }
    for (const Segment& s : hand.segments) {
      const WristTrajectory traj = SegmentWristTrajectory(take, static_cast<int>(h), s.collider,
                                                          s.begin, s.end, params.features.up_axis);
      for (int i = 0; i < traj.size(); ++i) {
        for (int d = 0; d < 3; ++d)
          hand.wrist_position.push_back(static_cast<float>(traj.positions[i][d]));
        float q[4];
        PutQuat(traj.rotations[i], q);
        hand.wrist_rotation.insert(hand.wrist_rotation.end(), q, q + 4);
      }
      const std::vector<float> feature = RawFeature(traj, params.features);
      hand.raw_features.insert(hand.raw_features.end(), feature.begin(), feature.end());
    }
    out.times.features += Since(t0);

    // Corrected variants.
    t0 = Clock::now();
    hand.variants.resize(classes.size());
    for (const Segment& s : hand.segments) {
      if (!s.interaction()) continue;
      CorrectSegment(take, static_cast<int>(h), models[h], s, classes, params, &hand);
    }
    out.times.correct += Since(t0);

    out.summary.segments += static_cast<int>(hand.segments.size());
    for (const Segment& s : hand.segments) out.summary.interaction_segments += s.interaction();
    out.summary.variant_frames += hand.variant_rows;
  }
  out.summary.name = take.name;
  out.summary.frames = take.num_frames();
  out.summary.seconds = out.times.load + out.times.segment + out.times.features + out.times.correct;
  return out;
}

void MergeHands(TakeResult&& part, TakeResult* into) {
  for (int side = 0; side < 2; ++side) {
    if (part.hands[side].present) into->hands[side] = std::move(part.hands[side]);
  }
  into->take = part.take;
  into->times.load += part.times.load;
  into->times.segment += part.times.segment;
  into->times.features += part.times.features;
  into->times.correct += part.times.correct;
  into->summary.name = part.summary.name;
  into->summary.frames = part.summary.frames;
  into->summary.segments += part.summary.segments;
  into->summary.interaction_segments += part.summary.interaction_segments;
  into->summary.variant_frames += part.summary.variant_frames;
  into->summary.seconds += part.summary.seconds;
}

// Appends one take's hand data to the database contents.
absl::Status Append(const TakeResult& r, int take_index, const std::string& take_name,
                    DatabaseContents* c) {
  for (int side = 0; side < 2; ++side) {
    const HandResult& hr = r.hands[side];
    if (!hr.present) continue;
    DbHand& h = c->hands[side];
    if (!h.present) {
      h.present = true;
      h.side = side == 0 ? Side::kLeft : Side::kRight;
      h.wrist = hr.wrist;
      h.joints = hr.joints;
      h.chain_lengths = hr.chain_lengths;
      h.rest_offsets = hr.rest_offsets;
      h.variants.resize(c->classes.size());
    } else if (h.chain_lengths != hr.chain_lengths) {
      return absl::InternalError(take_name + ": hand layout changed after the checks");
    }
    const int num_joints = h.num_joints();
    const int row0 = h.num_frames();
    const int variant0 = h.num_variant_rows;
    const int first_segment = c->num_segments();
    int row = row0, variant_row = variant0;
    for (size_t i = 0; i < hr.segments.size(); ++i) {
      const Segment& s = hr.segments[i];
      DbSegment d;
      d.hand = side;
      d.take = take_index;
      d.frame_begin = s.begin;
      d.frame_end = s.end;
      d.row_begin = row0 + s.begin;
      d.kind = s.interaction() ? SegmentKind::kInteraction : SegmentKind::kFree;
      d.class_id = hr.segment_class[i];
      d.variant_row = s.interaction() ? variant_row : -1;
      d.previous = i == 0 ? -1 : c->num_segments() - 1;
      d.next = i + 1 == hr.segments.size() ? -1 : c->num_segments() + 1;
      if (s.interaction()) variant_row += s.length();
      row += s.length();
      c->segments.push_back(d);
    }
    if (row - row0 != r.take.frames) {
      return absl::InternalError(take_name + ": segments do not cover the take");
    }
    for (int t = 0; t < r.take.frames; ++t) {
      h.frame_take.push_back(take_index);
      h.frame_index.push_back(t);
    }
    for (size_t i = 0; i < hr.segments.size(); ++i) {
      for (int t = hr.segments[i].begin; t < hr.segments[i].end; ++t) {
        h.frame_segment.push_back(first_segment + static_cast<int>(i));
      }
    }
    h.rotations.insert(h.rotations.end(), hr.rotations.begin(), hr.rotations.end());
    h.wrist_position.insert(h.wrist_position.end(), hr.wrist_position.begin(),
                            hr.wrist_position.end());
    h.wrist_rotation.insert(h.wrist_rotation.end(), hr.wrist_rotation.begin(),
                            hr.wrist_rotation.end());
    h.tip_clearance.insert(h.tip_clearance.end(), hr.tip_clearance.begin(), hr.tip_clearance.end());
    if (row0 == 0) h.num_contact_sensors = hr.num_contact_sensors;
    if (h.num_contact_sensors != hr.num_contact_sensors) {
      return absl::InternalError(take_name + ": contact sensor count changed between takes");
    }
    h.contact_sensors.insert(h.contact_sensors.end(), hr.contact_sensors.begin(),
                             hr.contact_sensors.end());
    for (size_t k = 0; k < c->classes.size(); ++k) {
      const DbVariant& from = hr.variants[k];
      DbVariant& to = h.variants[k];
      to.rotations.insert(to.rotations.end(), from.rotations.begin(), from.rotations.end());
      to.change.insert(to.change.end(), from.change.begin(), from.change.end());
      to.depth_before.insert(to.depth_before.end(), from.depth_before.begin(),
                             from.depth_before.end());
      to.depth_after.insert(to.depth_after.end(), from.depth_after.begin(), from.depth_after.end());
    }
    h.num_variant_rows = variant_row;
    (void)num_joints;
    c->raw_features.insert(c->raw_features.end(), hr.raw_features.begin(), hr.raw_features.end());
  }
  return absl::OkStatus();
}

}  // namespace

std::string BuildReport::Summary() const {
  std::string s;
  absl::StrAppend(&s, "takes ", takes.size(), ", hand-frames ", hand_frames, ", segments ",
                  segments, " (", interaction_segments, " interaction), corrected hand-frames ",
                  variant_frames, " × ", classes, " classes, jobs ", jobs, "\n");
  auto line = [&](const char* stage, double seconds, double frames, const char* unit) {
    absl::StrAppend(&s, absl::StrFormat("  %-9s %8.2f s   %12.0f %s/s\n", stage, seconds,
                                        seconds > 0 ? frames / seconds : 0.0, unit));
  };
  absl::StrAppend(&s, "stage        time      throughput (per thread for per-take stages)\n");
  absl::StrAppend(&s, absl::StrFormat("  %-9s %8.2f s   %12d classes (trees + distance grids)\n",
                                      "classes", times.classes, classes));
  line("load", times.load, hand_frames, "hand-frames");
  line("segment", times.segment, hand_frames, "hand-frames");
  line("features", times.features, hand_frames, "hand-frames");
  line("correct", times.correct, static_cast<double>(variant_frames) * classes, "hand-frame×class");
  line("index", times.index, segments, "segments");
  line("write", times.write, hand_frames, "hand-frames");
  absl::StrAppend(&s, absl::StrFormat("  wall      %8.2f s\n", wall_seconds));
  return s;
}

std::string UtcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&now, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string NewBuildId(const std::string& build_time, const std::string& manifest_hash) {
  std::random_device rd;
  return HexHash(
      Fnv1a(build_time.data(), build_time.size(),
            Fnv1a(manifest_hash.data(), manifest_hash.size(), (uint64_t{rd()} << 32) ^ rd())));
}

namespace {

// Called after each take is appended to the contents (in manifest order).
using TakeSink = std::function<absl::Status(DatabaseContents*)>;

// The build shared by BuildContents and BuildDatabase: fills *out (partitions built).
absl::Status RunBuild(const Manifest& manifest, const BuildOptions& options, BuildReport* report,
                      DatabaseContents* out, const TakeSink& sink) {
  const auto wall0 = Clock::now();
  BuildReport local_report;
  BuildReport& rep = report != nullptr ? *report : local_report;
  rep = BuildReport();
  const BuildParams& params = manifest.build;
  FS_RETURN_IF_ERROR(params.Validate());

  DatabaseContents& c = *out;
  c = DatabaseContents();
  c.generator = options.generator;
  c.build_time = UtcNow();
  c.manifest_json = manifest.text;
  c.manifest_hash = HexHash(Fnv1a(manifest.text.data(), manifest.text.size()));
  c.build_params_json = params.ToJson();
  {
    nlohmann::json j = nlohmann::json::parse(c.build_params_json);
    c.hand_model_json = j["hand_model"].dump();
  }
  c.features = params.features;
  c.knn = params.knn;
  c.build_id = NewBuildId(c.build_time, c.manifest_hash);

  // The database's class catalog: the manifest's without options.exclude_classes. Takes are
  // checked against the whole manifest when loaded and against this catalog once the excluded
  // takes are known.
  Manifest catalog = manifest;
  for (const std::string& x : options.exclude_classes) {
    const int k = catalog.FindClass(x);
    if (k < 0) return absl::InvalidArgumentError("--exclude-class: no class named \"" + x + "\"");
    catalog.classes.erase(catalog.classes.begin() + k);
  }
  // Canonical meshes of the class catalog.
  const auto classes0 = Clock::now();
  MeshCache mesh_cache;
  std::vector<ClassGeometry> classes;
  for (const ManifestClass& mc : catalog.classes) {
    MeshLoadOptions mo;
    mo.unit_scale = mc.unit_scale;
    const std::string where = manifest.path + ": classes." + mc.name;
    FS_ASSIGN_OR_RETURN(TriangleMesh mesh, WithContext(LoadMesh(mc.mesh, mo), where));
    GeometryOptions geo = params.canonical_geometry;
    geo.grid.threads = options.jobs;
    FS_ASSIGN_OR_RETURN(auto g, WithContext(MeshGeometry::Build(std::move(mesh), geo), where));
    ClassGeometry cg{g, g->bounds().center()};
    classes.push_back(cg);
    c.classes.push_back(
        {mc.name, mc.mesh_as_written, {cg.centre.x(), cg.centre.y(), cg.centre.z()}});
  }

  rep.times.classes = Since(classes0);
  // The takes to build: the selected splits; exclusions are matched against take names after
  // loading (a name is only known from the take file).
  std::vector<const ManifestTake*> selected;
  for (const ManifestTake& t : manifest.takes) {
    if (std::find(params.splits.begin(), params.splits.end(), t.split) != params.splits.end()) {
      selected.push_back(&t);
    }
  }
  if (selected.empty()) {
    return absl::InvalidArgumentError(manifest.path + ": no take is in the selected splits");
  }
  // Positions (in `selected`, i.e. manifest order) of the takes this build keeps: every one, or
  // this shard's.
  if (options.shard_count < 1 || options.shard_index < 0 ||
      options.shard_index >= options.shard_count) {
    return absl::InvalidArgumentError(absl::StrCat("--shard ", options.shard_index, "/",
                                                   options.shard_count, ": need 0 <= I < N"));
  }
  const bool sharded = options.shard_count > 1;
  const int selected_count = static_cast<int>(selected.size());
  std::vector<int> positions;
  {
    std::vector<const ManifestTake*> mine;
    for (size_t i = 0; i < selected.size(); ++i) {
      if (static_cast<int>(i % options.shard_count) != options.shard_index) continue;
      mine.push_back(selected[i]);
      positions.push_back(static_cast<int>(i));
    }
    if (mine.empty()) {
      return absl::InvalidArgumentError(
          absl::StrCat(manifest.path, ": shard ", options.shard_index, "/", options.shard_count,
                       " has no takes (the manifest selects ", selected.size(), ")"));
    }
    selected = std::move(mine);
  }
  int jobs =
      options.jobs > 0 ? options.jobs : static_cast<int>(std::thread::hardware_concurrency());
  jobs = std::clamp(jobs, 1, std::max(1, static_cast<int>(selected.size())));
  rep.jobs = jobs;
  const int window = options.max_takes_in_flight > 0 ? options.max_takes_in_flight : 2 * jobs;

  // Takes stream through in manifest order: work units are (take, hand) pairs, claimed in order
  // by `jobs` workers, at most `window` takes ahead of the next one to assemble. The first unit
  // of a take loads it (the second waits for the load); the main thread assembles finished takes
  // in manifest order (checks that need the takes before it, Append, the sink) and drops them, so
  // at most `window` takes and their results are held whatever the manifest's size. The first
  // error in manifest order is reported whatever the number of jobs (work stops being handed
  // out after a failure).
  struct Slot {
    std::mutex mu;
    std::condition_variable loaded_cv;
    bool load_done = false;
    absl::StatusOr<LoadedTake> loaded = absl::UnknownError("not loaded");
    bool excluded = false;
    std::array<std::optional<absl::StatusOr<TakeResult>>, 2> hands;
    int hands_done = 0;  // units finished (2 per take; a unit beyond the take's hands is a no-op)
  };
  const size_t n = selected.size();
  std::vector<std::unique_ptr<Slot>> slots(n);
  for (auto& sl : slots) sl = std::make_unique<Slot>();
  std::mutex mu;  // guards next_unit, assembled, stop
  std::condition_variable cv;
  size_t next_unit = 0, assembled = 0;
  bool stop = false;
  Progress progress("ingest", static_cast<long>(n));

  auto worker = [&]() {
    for (;;) {
      size_t u;
      {
        std::unique_lock<std::mutex> lock(mu);
        cv.wait(lock,
                [&] { return stop || next_unit >= 2 * n || next_unit / 2 < assembled + window; });
        if (stop || next_unit >= 2 * n) return;
        u = next_unit++;
      }
      const size_t i = u / 2;
      const int h = static_cast<int>(u % 2);
      Slot& sl = *slots[i];
      if (h == 0) {
        absl::StatusOr<LoadedTake> l = LoadForBuild(manifest, *selected[i], &mesh_cache);
        bool excluded = false;
        if (l.ok()) {
          excluded = std::find(options.exclude_takes.begin(), options.exclude_takes.end(),
                               l->take->name) != options.exclude_takes.end();
        }
        std::lock_guard<std::mutex> lock(sl.mu);
        sl.loaded = std::move(l);
        sl.excluded = excluded;
        sl.load_done = true;
        sl.loaded_cv.notify_all();
      } else {
        std::unique_lock<std::mutex> lock(sl.mu);
        sl.loaded_cv.wait(lock, [&] { return sl.load_done; });
      }
      // The take is loaded (and stays so until both units are done).
      std::optional<absl::StatusOr<TakeResult>> result;
      if (sl.loaded.ok() && !sl.excluded && h < static_cast<int>(sl.loaded->take->hands.size())) {
        result = ProcessTake(catalog, *selected[i], *sl.loaded, classes, h);
      }
      bool failed = result.has_value() && !result->ok();
      {
        std::lock_guard<std::mutex> lock(sl.mu);
        if (result.has_value()) sl.hands[h] = std::move(*result);
        ++sl.hands_done;
        if (h == 0 && !sl.loaded.ok()) failed = true;
      }
      std::lock_guard<std::mutex> lock(mu);
      if (failed) stop = true;
      cv.notify_all();
    }
  };
  std::vector<std::thread> threads;
  for (int j = 0; j < jobs; ++j) threads.emplace_back(worker);
  auto stop_workers = [&]() {
    {
      std::lock_guard<std::mutex> lock(mu);
      stop = true;
    }
    cv.notify_all();
    for (std::thread& t : threads) t.join();
    threads.clear();
  };

  // Assembly, in manifest order.
  std::vector<std::string> names;
  std::vector<const ManifestTake*> name_owner;  // the manifest entry of each of names
  std::vector<std::string> excluded_found;
  std::vector<int> kept;
  std::array<std::optional<std::array<int, kNumFingers>>, 2> layout;
  std::array<std::string, 2> layout_from;
  absl::Status failure;
  for (size_t i = 0; i < n && failure.ok(); ++i) {
    Slot& sl = *slots[i];
    {
      std::unique_lock<std::mutex> lock(mu);
      // Done, or stopped by a failure with this take's claimed units done (the failure is then
      // this take's own: units are claimed in order).
      cv.wait(lock, [&] {
        const int claimed =
            next_unit <= 2 * i ? 0 : static_cast<int>(std::min<size_t>(2, next_unit - 2 * i));
        std::lock_guard<std::mutex> slot_lock(sl.mu);
        return sl.hands_done == 2 || (stop && sl.hands_done == claimed);
      });
    }
    std::lock_guard<std::mutex> slot_lock(sl.mu);
    const bool complete = sl.hands_done == 2;
    auto check = [&]() -> absl::Status {
      FS_RETURN_IF_ERROR(sl.loaded.status());
      const Take& take = *sl.loaded->take;
      if (sl.excluded) {
        excluded_found.push_back(take.name);
        names.push_back(take.name);
        name_owner.push_back(selected[i]);
        return absl::OkStatus();
      }
      if (auto it = std::find(names.begin(), names.end(), take.name); it != names.end()) {
        // Both entries by their place in the manifest (a file may be listed twice).
        auto place = [&](const ManifestTake* t) {
          const std::string index = absl::StrCat("takes[", t - manifest.takes.data(), "]");
          return t->name == index ? index : absl::StrCat(index, " (", t->name, ")");
        };
        return absl::InvalidArgumentError(absl::StrCat(
            manifest.path, ": ", place(selected[i]), ": take name \"", take.name,
            "\" is used twice (first by ", place(name_owner[it - names.begin()]), ")"));
      }
      names.push_back(take.name);
      name_owner.push_back(selected[i]);
      for (const Collider& col : take.colliders) {
        if (catalog.FindClass(col.class_name) < 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              selected[i]->name, ": collider \"", col.name, "\" has class \"", col.class_name,
              "\", which is excluded from the catalog; exclude the take too"));
        }
      }
      for (const TakeHand& th : take.hands) {
        const int side = th.side == Side::kLeft ? 0 : 1;
        const auto chains = ChainLengths(th);
        if (!layout[side]) {
          layout[side] = chains;
          layout_from[side] = selected[i]->name;
        } else if (*layout[side] != chains) {
          return absl::InvalidArgumentError(absl::StrCat(
              selected[i]->name, ": the ", SideName(th.side), " hand's finger chains have ",
              ChainText(chains), " joints, those of ", layout_from[side], " ",
              ChainText(*layout[side]), " (one joint layout per side; retarget the take first)"));
        }
      }
      TakeResult r;
      for (auto& part : sl.hands) {
        if (!part.has_value()) continue;
        FS_RETURN_IF_ERROR(part->status());
        MergeHands(*std::move(*part), &r);
      }
      const int take_index = static_cast<int>(c.takes.size());
      c.takes.push_back(r.take);
      FS_RETURN_IF_ERROR(Append(r, take_index, selected[i]->name, &c));
      kept.push_back(positions[i]);
      rep.takes.push_back(r.summary);
      rep.times.load += r.times.load;
      rep.times.segment += r.times.segment;
      rep.times.features += r.times.features;
      rep.times.correct += r.times.correct;
      for (const HandResult& hr : r.hands) rep.hand_frames += hr.present ? r.take.frames : 0;
      rep.variant_frames += r.summary.variant_frames;
      if (options.progress) {
        const TakeSummary& s = r.summary;
        progress.Message(absl::StrFormat(
            "  [%4d/%d] %-28s %6d frames %4d segments (%d interaction) %6.2f s", i + 1, n, s.name,
            s.frames, s.segments, s.interaction_segments, s.seconds));
      }
      return sink(&c);
    };
    failure = check();
    if (failure.ok() && !complete) {
      failure = absl::InternalError("the build stopped before take " + selected[i]->name);
    }
    sl.loaded = absl::UnknownError("assembled");  // the take and its results are dropped
    sl.hands = {};
    {
      std::lock_guard<std::mutex> lock(mu);
      assembled = i + 1;
    }
    cv.notify_all();
    if (options.progress) progress.Update(static_cast<long>(i + 1), selected[i]->name);
  }
  stop_workers();
  progress.Finish();
  FS_RETURN_IF_ERROR(failure);

  for (const std::string& x : options.exclude_takes) {
    if (std::find(excluded_found.begin(), excluded_found.end(), x) == excluded_found.end() &&
        !sharded) {
      return absl::InvalidArgumentError("--exclude: no take named \"" + x + "\"");
    }
  }
  if (c.takes.empty()) return absl::InvalidArgumentError("every take was excluded");
  if (sharded) {
    nlohmann::json j = nlohmann::json::parse(c.build_params_json);
    j["shard"] = {{"index", options.shard_index},
                  {"count", options.shard_count},
                  {"positions", kept},
                  {"selected", selected_count},
                  {"exclude_takes", options.exclude_takes},
                  {"excluded_found", excluded_found},
                  {"exclude_classes", options.exclude_classes}};
    c.build_params_json = j.dump(2);  // as BuildParams::ToJson writes it
  }

  const auto t0 = Clock::now();
  FS_RETURN_IF_ERROR(BuildPartitions(&c));
  rep.times.index = Since(t0);
  rep.classes = static_cast<int>(c.classes.size());
  rep.segments = c.num_segments();
  for (const DbSegment& s : c.segments) rep.interaction_segments += s.interaction();
  rep.wall_seconds = Since(wall0);
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<DatabaseContents> BuildContents(const Manifest& manifest,
                                               const BuildOptions& options, BuildReport* report) {
  DatabaseContents c;
  FS_RETURN_IF_ERROR(
      RunBuild(manifest, options, report, &c, [](DatabaseContents*) { return absl::OkStatus(); }));
  return c;
}

absl::Status BuildDatabase(const Manifest& manifest, const std::string& out_path,
                           const BuildOptions& options, BuildReport* report) {
  const auto wall0 = Clock::now();
  BuildReport local_report;
  BuildReport& rep = report != nullptr ? *report : local_report;
  // The takes' rows go to the file as they are assembled (DatabaseStreamWriter), so the build
  // holds the window's takes and the small tables only.
  const absl::Status written =
      CommitFileAtomically(out_path, [&](const std::string& tmp) -> absl::Status {
        FS_ASSIGN_OR_RETURN(auto writer, DatabaseStreamWriter::Create(tmp));
        double flush_seconds = 0;
        DatabaseContents c;
        FS_RETURN_IF_ERROR(RunBuild(manifest, options, &rep, &c, [&](DatabaseContents* cc) {
          const auto t = Clock::now();
          absl::Status s = writer->Flush(cc);
          flush_seconds += Since(t);
          return s;
        }));
        const auto t0 = Clock::now();
        FS_RETURN_IF_ERROR(writer->Finish(c));
        rep.times.write = flush_seconds + Since(t0);
        return absl::OkStatus();
      });
  FS_RETURN_IF_ERROR(written);
  rep.wall_seconds = Since(wall0);
  return absl::OkStatus();
}

}  // namespace fingersynth::ingest
