#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>

#include "core/correction.h"
#include "core/progress.h"
#include "core/segmentation.h"
#include "core/stats.h"
#include "core/take.h"
#include "tools/fingersynth/commands.h"

namespace fingersynth::cli {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

struct LoadedTake {
  Take take;
  std::vector<HandModel> models;
};

// Hand model of the inspect / correct commands (--radius-scale, --tip-length-ratio).
HandModelOptions& CliHandModel() {
  static HandModelOptions options;
  return options;
}

void AddHandModelOptions(CLI::App* cmd) {
  cmd->add_option("--radius-scale", CliHandModel().radius_scale,
                  "Scale of the finger capsule radii (calibration to a capture)")
      ->capture_default_str();
  cmd->add_option("--tip-length-ratio", CliHandModel().tip_length_ratio,
                  "Extrapolated fingertip length as a fraction of the last bone")
      ->capture_default_str();
}

absl::StatusOr<LoadedTake> Load(const std::string& path, MeshCache* cache) {
  LoadedTake lt;
  FS_ASSIGN_OR_RETURN(lt.take, LoadTake(path, {.mesh_cache = cache}));
  for (const TakeHand& h : lt.take.hands) {
    auto model = HandModel::Build(lt.take.motion_of(h).skeleton(), h.resolved, CliHandModel());
    if (!model.ok())
      return WithContext(model.status(), absl::StrCat(path, ": ", SideName(h.side), " hand"));
    lt.models.push_back(*std::move(model));
  }
  return lt;
}

nlohmann::json SummaryJson(const Summary& s, double scale) {
  return {{"mean", s.mean * scale},
          {"p50", s.p50 * scale},
          {"p95", s.p95 * scale},
          {"max", s.max * scale}};
}

int RunInspect(const std::string& path, const std::string& report_path) {
  const auto t0 = Clock::now();
  MeshCache cache;
  auto lt = Load(path, &cache);
  if (!lt.ok()) return Fail(lt.status());
  const Take& take = lt->take;
  const double load_s = Seconds(t0);
  std::printf("take %s: %d frames at %.1f fps (%.1f s), loaded in %.2f s\n", take.name.c_str(),
              take.num_frames(), 1.0 / take.frame_time(), take.num_frames() * take.frame_time(),
              load_s);
  nlohmann::json report = {
      {"take", take.name}, {"frames", take.num_frames()}, {"fps", 1.0 / take.frame_time()}};
  for (size_t mi = 0; mi < take.motions.size(); ++mi) {
    const TakeMotion& m = take.motions[mi];
    const Skeleton& sk = m.motion->skeleton();
    std::printf("  motion %-6s %s: %d joints, %d channels\n", m.id.c_str(), m.path.c_str(),
                sk.num_joints(), sk.num_channels());
    nlohmann::json mj = {{"id", m.id},
                         {"path", m.path},
                         {"joints", sk.num_joints()},
                         {"channels", sk.num_channels()}};
    // What hand detection finds in this file, side by side (one-hand files as the take reads them:
    // a ManipNet-style WRIST skeleton takes its side from the take's hand). A single-joint track
    // (an object's pose) has no hands to look for.
    if (sk.num_joints() > 1) {
      std::optional<Side> single;
      for (const TakeHand& h : take.hands) {
        if (h.motion == static_cast<int>(mi) && sk.Find("WRIST") >= 0) single = h.side;
      }
      for (const HandSearch& hs : FindHands(sk, single)) {
        std::string what = HandSearchOutcomeName(hs.outcome);
        std::replace(what.begin(), what.end(), '_', ' ');
        if (hs.outcome == HandSearchOutcome::kFound) {
          what = absl::StrCat("found by ", hs.rule, " (wrist ", hs.wrist, ")");
        } else if (!hs.rule.empty()) {
          what =
              absl::StrCat(what, " (", hs.rule, hs.wrist.empty() ? "" : ", wrist ", hs.wrist, ")");
        }
        std::printf("    %s hand: %s: %s\n", SideName(hs.side), what.c_str(), hs.reason.c_str());
        mj["hand_search"].push_back({{"side", SideName(hs.side)},
                                     {"outcome", HandSearchOutcomeName(hs.outcome)},
                                     {"rule", hs.rule},
                                     {"wrist", hs.wrist},
                                     {"finger_chains", hs.finger_chains},
                                     {"reason", hs.reason}});
      }
    }
    report["motions"].push_back(mj);
  }
  for (const Collider& c : take.colliders) {
    const TriangleMesh& mesh = c.geometry->mesh();
    std::printf("  collider %s (class %s): %zu triangles, %s, %s\n", c.name.c_str(),
                c.class_name.c_str(), mesh.faces.size(), mesh.closed() ? "closed" : "open",
                c.pose.kind == ColliderPoseSource::Kind::kTrack   ? "tracked"
                : c.pose.kind == ColliderPoseSource::Kind::kJoint ? "attached to a joint"
                                                                  : "static");
    report["colliders"].push_back({{"name", c.name},
                                   {"class", c.class_name},
                                   {"triangles", mesh.faces.size()},
                                   {"closed", mesh.closed()}});
  }
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& hand = take.hands[h];
    const HandModel& model = lt->models[h];
    const auto ts = Clock::now();
    auto segments = SegmentHand(take, static_cast<int>(h), model);
    if (!segments.ok()) return Fail(segments.status());
    const double seg_s = Seconds(ts);
    int interaction_frames = 0, interaction_segments = 0;
    for (const Segment& s : *segments) {
      if (s.interaction()) interaction_frames += s.length(), ++interaction_segments;
    }
    // The capture's own penetration (mocap calibration makes real fingers sink into nominal
    // meshes).
    const auto tp = Clock::now();
    std::vector<double> depth(take.num_frames());
    std::vector<Iso3> globals;
    for (int t = 0; t < take.num_frames(); ++t) {
      take.motion_of(hand).GlobalTransforms(t, &globals);
      depth[t] = PosePenetration(model, globals, PlaceColliders(take, static_cast<int>(h), t));
    }
    const double pen_s = Seconds(tp);
    const Summary pen = Summarize(depth);
    std::printf(
        "  %s hand (found by %s, wrist %s): %zu segments, %d interaction (%.1f%% of frames); "
        "segmentation %.0f fps\n",
        SideName(hand.side), hand.map.preset.c_str(), hand.map.wrist.c_str(), segments->size(),
        interaction_segments, 100.0 * interaction_frames / take.num_frames(),
        take.num_frames() / seg_s);
    const std::string detection =
        hand.map.detection.empty() ? "an explicit hand map" : hand.map.detection;
    std::printf("    rule %s: %s\n", hand.map.preset.c_str(), detection.c_str());
    std::printf(
        "    captured finger penetration: mean %.2f mm, p95 %.2f mm, max %.2f mm, %.1f%% of frames "
        "> 1 mm "
        "(%.0f fps)\n",
        pen.mean * 1e3, pen.p95 * 1e3, pen.max * 1e3, 100 * FractionAbove(depth, 1e-3),
        take.num_frames() / pen_s);
    nlohmann::json hj = {
        {"side", SideName(hand.side)},
        {"preset", hand.map.preset},
        {"rule", hand.map.preset},
        {"wrist", hand.map.wrist},
        {"detection", detection},
        {"segments", segments->size()},
        {"interaction_segments", interaction_segments},
        {"interaction_fraction", static_cast<double>(interaction_frames) / take.num_frames()},
        {"captured_penetration_mm", SummaryJson(pen, 1e3)},
        {"segmentation_fps", take.num_frames() / seg_s}};
    for (const Segment& s : *segments) {
      hj["segment_list"].push_back(
          {s.begin, s.end, s.collider >= 0 ? take.colliders[s.collider].class_name : ""});
    }
    report["hands"].push_back(hj);
  }
  if (!report_path.empty()) {
    absl::Status s = WriteFileAtomically(report_path, report.dump(2) + "\n");
    if (!s.ok()) return Fail(s);
    std::printf("report: %s\n", report_path.c_str());
  }
  return 0;
}

int RunCorrect(const std::string& path, const std::string& out_dir,
               const CorrectionOptions& options) {
  const auto t0 = Clock::now();
  MeshCache cache;
  auto lt = Load(path, &cache);
  if (!lt.ok()) return Fail(lt.status());
  const Take& take = lt->take;
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec)
    return Fail(
        absl::InternalError(absl::StrCat(out_dir, ": cannot create folder: ", ec.message())));
  std::printf("take %s: %d frames, %zu hands, %zu colliders (loaded in %.2f s)\n",
              take.name.c_str(), take.num_frames(), take.hands.size(), take.colliders.size(),
              Seconds(t0));
  nlohmann::json report = {{"take", take.name}, {"tolerance_mm", options.tolerance_m * 1e3}};
  std::vector<Motion> corrected(take.motions.size());
  std::vector<bool> touched(take.motions.size(), false);
  for (size_t m = 0; m < take.motions.size(); ++m) corrected[m] = *take.motions[m].motion;
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& hand = take.hands[h];
    Progress progress(absl::StrCat("correct ", SideName(hand.side), " hand"), take.num_frames());
    const auto tc = Clock::now();
    Motion out;
    auto stats = CorrectTakeHand(take, static_cast<int>(h), lt->models[h], options, &out,
                                 [&](int frame) { progress.Update(frame); });
    progress.Finish();
    if (!stats.ok()) return Fail(stats.status());
    const double secs = Seconds(tc);
    // Copy this hand's finger channels into the motion file's corrected copy (two hands may share
    // one file).
    Motion& dst = corrected[hand.motion];
    for (int j : hand.resolved.FingerJoints()) {
      const Joint& joint = dst.skeleton().joint(j);
      dst.mutable_channels().middleCols(joint.first_channel, joint.channels.size()) =
          out.channels().middleCols(joint.first_channel, joint.channels.size());
    }
    touched[hand.motion] = true;
    // What the correction costs: mean geodesic angle between corrected and captured finger joints.
    double angle = 0;
    const std::vector<int> finger_joints = hand.resolved.FingerJoints();
    const Motion& captured = take.motion_of(hand);
    for (int t = 0; t < captured.num_frames(); ++t) {
      for (int j : finger_joints)
        angle += GeodesicAngle(captured.LocalRotation(t, j), out.LocalRotation(t, j));
    }
    angle *= kRadToDeg / std::max<size_t>(1, finger_joints.size() * captured.num_frames());
    const Summary before = Summarize(stats->depth_before), after = Summarize(stats->depth_after);
    std::printf(
        "  %s hand: %d/%d frames changed; penetration max %.2f → %.2f mm, p95 %.2f → %.2f mm, "
        "frames > 1 mm %.1f%% → %.1f%%; mean joint angle change %.2f°; %.0f fps\n",
        SideName(hand.side), stats->frames_changed, stats->frames, before.max * 1e3,
        after.max * 1e3, before.p95 * 1e3, after.p95 * 1e3,
        100 * FractionAbove(stats->depth_before, 1e-3),
        100 * FractionAbove(stats->depth_after, 1e-3), angle, stats->frames / secs);
    report["hands"].push_back({{"side", SideName(hand.side)},
                               {"frames_changed", stats->frames_changed},
                               {"penetration_before_mm", SummaryJson(before, 1e3)},
                               {"penetration_after_mm", SummaryJson(after, 1e3)},
                               {"frames_over_1mm_before", FractionAbove(stats->depth_before, 1e-3)},
                               {"frames_over_1mm_after", FractionAbove(stats->depth_after, 1e-3)},
                               {"mean_correction_magnitude", Summarize(stats->magnitude).mean},
                               {"mean_joint_angle_change_deg", angle},
                               {"ik_iterations", stats->ik_iterations},
                               {"seconds", secs}});
  }
  for (size_t m = 0; m < take.motions.size(); ++m) {
    if (!touched[m]) continue;
    const std::string file =
        (std::filesystem::path(out_dir) / std::filesystem::path(take.motions[m].path).filename())
            .string();
    absl::Status s = WriteBvh(corrected[m], file);
    if (!s.ok()) return Fail(s);
    std::printf("  wrote %s\n", file.c_str());
    report["outputs"].push_back(file);
  }
  const std::string report_path = (std::filesystem::path(out_dir) / "report.json").string();
  absl::Status s = WriteFileAtomically(report_path, report.dump(2) + "\n");
  if (!s.ok()) return Fail(s);
  std::printf("  report %s (total %.1f s)\n", report_path.c_str(), Seconds(t0));
  return 0;
}

// Geometry of chosen frames as JSON, for plots and viewers: joint positions with parents, finger
// capsules and the colliders' triangles in world coordinates (metres).
int RunFrames(const std::string& path, const std::vector<int>& frames, const std::string& out) {
  MeshCache cache;
  auto lt = Load(path, &cache);
  if (!lt.ok()) return Fail(lt.status());
  const Take& take = lt->take;
  nlohmann::json doc = {{"take", take.name}, {"units", "metres"}};
  std::vector<Iso3> g;
  for (int t : frames) {
    if (t < 0 || t >= take.num_frames()) {
      return Fail(
          UsageError(absl::StrCat(path, ": frame ", t, " outside [0, ", take.num_frames(), ")")));
    }
    nlohmann::json fj = {{"frame", t}};
    for (const TakeMotion& m : take.motions) {
      m.motion->GlobalTransforms(t, &g);
      for (int j = 0; j < m.motion->skeleton().num_joints(); ++j) {
        const Vec3 p = g[j].translation();
        fj["joints"].push_back({{"name", m.motion->skeleton().joint(j).name},
                                {"parent", m.motion->skeleton().joint(j).parent},
                                {"p", {p.x(), p.y(), p.z()}},
                                {"motion", m.id}});
      }
    }
    for (size_t h = 0; h < take.hands.size(); ++h) {
      take.motion_of(take.hands[h]).GlobalTransforms(t, &g);
      std::vector<Capsule> caps;
      lt->models[h].Capsules(g, &caps);
      for (const Capsule& c : caps) {
        fj["capsules"].push_back({{"a", {c.a.x(), c.a.y(), c.a.z()}},
                                  {"b", {c.b.x(), c.b.y(), c.b.z()}},
                                  {"r", c.radius},
                                  {"hand", SideName(take.hands[h].side)}});
      }
    }
    for (size_t c = 0; c < take.colliders.size(); ++c) {
      const Iso3 pose = take.ColliderPose(static_cast<int>(c), t);
      const TriangleMesh& mesh = take.colliders[c].geometry->mesh();
      nlohmann::json v = nlohmann::json::array(), f = nlohmann::json::array();
      for (const Vec3& x : mesh.vertices) {
        const Vec3 w = pose * x;
        v.push_back({w.x(), w.y(), w.z()});
      }
      for (const auto& tri : mesh.faces) f.push_back({tri[0], tri[1], tri[2]});
      fj["colliders"].push_back({{"name", take.colliders[c].name},
                                 {"class", take.colliders[c].class_name},
                                 {"vertices", v},
                                 {"faces", f}});
    }
    doc["frames"].push_back(fj);
  }
  absl::Status s = WriteFileAtomically(out, doc.dump() + "\n");
  if (!s.ok()) return Fail(s);
  return 0;
}

}  // namespace

void RegisterCoreCommands(CLI::App& app) {
  auto* frames =
      app.add_subcommand("frames", "Export the geometry of some frames as JSON (for plots)");
  static std::string frames_take, frames_out;
  static std::vector<int> frame_list;
  frames->add_option("take", frames_take, "Take JSON file")->required();
  frames->add_option("--frames", frame_list, "Frame indices")->required()->delimiter(',');
  frames->add_option("--out", frames_out, "Output JSON file")->required();
  frames->callback([&]() { std::exit(RunFrames(frames_take, frame_list, frames_out)); });

  auto* inspect = app.add_subcommand(
      "inspect", "Summarize a take: hands, colliders, segmentation, penetration");
  static std::string inspect_take, inspect_report;
  inspect->add_option("take", inspect_take, "Take JSON file")->required();
  inspect->add_option("--report", inspect_report, "Also write the summary as JSON here");
  AddHandModelOptions(inspect);
  inspect->callback([&]() { std::exit(RunInspect(inspect_take, inspect_report)); });

  auto* correct =
      app.add_subcommand("correct", "Remove finger penetration from a take's captured fingers");
  static std::string correct_take, correct_out;
  static CorrectionOptions options;
  correct->add_option("take", correct_take, "Take JSON file")->required();
  correct->add_option("--out", correct_out, "Output folder for corrected BVH files and report.json")
      ->required();
  static double tolerance_mm = options.tolerance_m * 1e3;
  correct->add_option("--tolerance-mm", tolerance_mm, "Accepted penetration depth, millimetres")
      ->check(CLI::Range(0.0, 100.0))
      ->capture_default_str();
  correct->add_option("--max-passes", options.max_passes_per_finger, "Push-out steps per finger")
      ->capture_default_str();
  AddHandModelOptions(correct);
  correct->callback([&]() {
    options.tolerance_m = tolerance_mm * 1e-3;
    std::exit(RunCorrect(correct_take, correct_out, options));
  });
}

}  // namespace fingersynth::cli
