// `fingersynth view DIR`: a self-contained HTML page that plays a synthesis output (or a take): the
// skeletons with their finger capsules, the colliders, penetrating capsules highlighted, and a
// timeline with the penetration and (where the take has captured fingers) angle-error curves.
//
// The page is the viewer template (clients/viewer, built with the project: three.js bundled, no
// network) with the scene JSON in place of its placeholder; the scene format is documented in
// clients/viewer/README.md. Computed here, not in the browser: joint positions (forward
// kinematics), fingertips, capsule depths as the correction counts them (the palm part of each
// finger's first bone excluded), collider poses, and the metrics of synth/metrics.h.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "absl/strings/escaping.h"
#include "absl/strings/str_replace.h"
#include "core/bvh.h"
#include "core/correction.h"
#include "core/file_io.h"
#include "core/hand_model.h"
#include "core/options_json.h"
#include "core/take.h"
#include "synth/metrics.h"
#include "synth/synthesize.h"
#include "tools/fingersynth/commands.h"

#ifndef FINGERSYNTH_VIEWER_TEMPLATE
#define FINGERSYNTH_VIEWER_TEMPLATE ""
#endif

namespace fingersynth::cli {
namespace {

namespace fs = std::filesystem;
constexpr const char* kPlaceholder = "__FINGERSYNTH_SCENE__";

struct ViewFlags {
  std::string in, take, db, out, template_path, up = "auto";
  int first = 0, last = -1, stride = 1;
  int max_frames = 20000;
  bool no_captured = false;
};

template <typename T>
std::string Base64Of(const std::vector<T>& v) {
  return absl::Base64Escape(
      absl::string_view(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T)));
}

// True if any finger joint of the take's hands turns by more than `deg` over the take: captured
// fingers, against frozen ones (a body clip whose fingers were never captured).
bool HasCapturedFingers(const Take& take, double deg) {
  for (const TakeHand& h : take.hands) {
    const Motion& m = take.motion_of(h);
    for (int j : h.resolved.FingerJoints()) {
      const Quat q0 = m.LocalRotation(0, j);
      for (int f = 1; f < m.num_frames(); ++f) {
        if (q0.angularDistance(m.LocalRotation(f, j)) > deg * kDegToRad) return true;
      }
    }
  }
  return false;
}

absl::StatusOr<Vec3> UpAxis(const std::string& up, const Take& take) {
  static const std::vector<std::pair<std::string, Vec3>> kAxes = {
      {"x", Vec3::UnitX()},   {"y", Vec3::UnitY()},   {"z", Vec3::UnitZ()},
      {"-x", -Vec3::UnitX()}, {"-y", -Vec3::UnitY()}, {"-z", -Vec3::UnitZ()}};
  for (const auto& [name, axis] : kAxes) {
    if (up == name) return axis;
  }
  if (up != "auto") {
    return UsageError(absl::StrCat("--up \"", up, "\": expected auto, x, y, z, -x, -y or -z"));
  }
  // A body's head above its root, averaged over the take, else +Y (BVH's usual convention).
  for (const TakeMotion& tm : take.motions) {
    const Skeleton& sk = tm.motion->skeleton();
    int head = -1;
    for (int j = 0; j < sk.num_joints() && head < 0; ++j) {
      std::string n = sk.joint(j).name;
      for (char& c : n) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      if (n.find("head") != std::string::npos && n.find("top") == std::string::npos) head = j;
    }
    if (head <= 0) continue;
    Vec3 sum = Vec3::Zero();
    const int step = std::max(1, tm.motion->num_frames() / 50);
    for (int f = 0; f < tm.motion->num_frames(); f += step) {
      sum += tm.motion->GlobalTransform(f, head).translation() -
             tm.motion->GlobalTransform(f, 0).translation();
    }
    if (!(sum.norm() > 0)) continue;
    int best = 0;
    for (int i = 1; i < 6; ++i) {
      if (kAxes[i].second.dot(sum) > kAxes[best].second.dot(sum)) best = i;
    }
    return kAxes[best].second;
  }
  return Vec3(Vec3::UnitY());
}

// One skeleton of the scene: every motion of the take (their joints in one list, several roots)
// plus a fingertip joint per finger, and the finger capsules of each hand.
struct SceneSkeleton {
  nlohmann::json json;
  nlohmann::json capsules = nlohmann::json::array();
  std::vector<float> depth;  // frames × capsules
  int num_capsules = 0;
};

SceneSkeleton BuildSkeleton(const std::string& name, const Take& take,
                            const std::vector<const Motion*>& motions,
                            const std::vector<HandModel>& models, const std::vector<int>& frames,
                            int skeleton_index, const CorrectionOptions& counting) {
  SceneSkeleton out;
  std::vector<std::string> names;
  std::vector<int> parents, base(motions.size(), 0);
  const bool prefix = motions.size() > 1;
  for (size_t m = 0; m < motions.size(); ++m) {
    base[m] = static_cast<int>(names.size());
    const Skeleton& sk = motions[m]->skeleton();
    for (int j = 0; j < sk.num_joints(); ++j) {
      names.push_back(prefix ? absl::StrCat(take.motions[m].id, "/", sk.joint(j).name)
                             : sk.joint(j).name);
      parents.push_back(sk.joint(j).parent >= 0 ? base[m] + sk.joint(j).parent : -1);
    }
  }
  // Fingertips, and the capsules as (joint a, joint b) pairs.
  struct CapsuleRef {
    int hand, finger, bone;
  };
  std::vector<CapsuleRef> refs;
  std::vector<int> hand_joints;
  std::vector<std::array<int, kNumFingers>> tip_of(take.hands.size());
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const int b = base[take.hands[h].motion];
    const HandModel& model = models[h];
    hand_joints.push_back(b + model.hand().wrist);
    for (int f = 0; f < kNumFingers; ++f) {
      const std::vector<int>& chain = model.joints(f);
      for (int j : chain) hand_joints.push_back(b + j);
      tip_of[h][f] = static_cast<int>(names.size());
      names.push_back(absl::StrCat(names[b + chain.back()], "_tip"));
      parents.push_back(b + chain.back());
      hand_joints.push_back(tip_of[h][f]);
      for (int k = 0; k < static_cast<int>(chain.size()); ++k) {
        const int a = b + chain[k];
        const int z = k + 1 < static_cast<int>(chain.size()) ? b + chain[k + 1] : tip_of[h][f];
        out.capsules.push_back({{"skeleton", skeleton_index},
                                {"joint_a", a},
                                {"joint_b", z},
                                {"radius", model.radius(f, k)},
                                {"name", names[a]}});
        refs.push_back({static_cast<int>(h), f, k});
      }
    }
  }
  out.num_capsules = static_cast<int>(refs.size());
  const size_t J = names.size();
  std::vector<float> positions;
  positions.reserve(frames.size() * J * 3);
  out.depth.reserve(frames.size() * refs.size());
  std::vector<std::vector<Iso3>> globals(motions.size());
  std::vector<PlacedCollider> placed;
  std::vector<Vec3> points;
  for (int frame : frames) {
    for (size_t m = 0; m < motions.size(); ++m) motions[m]->GlobalTransforms(frame, &globals[m]);
    std::vector<Vec3> pos(J, Vec3::Zero());
    for (size_t m = 0; m < motions.size(); ++m) {
      for (size_t j = 0; j < globals[m].size(); ++j) pos[base[m] + j] = globals[m][j].translation();
    }
    std::vector<std::array<std::vector<Vec3>, kNumFingers>> finger_points(take.hands.size());
    for (size_t h = 0; h < take.hands.size(); ++h) {
      for (int f = 0; f < kNumFingers; ++f) {
        models[h].FingerPoints(globals[take.hands[h].motion], f, &finger_points[h][f]);
        pos[tip_of[h][f]] = finger_points[h][f].back();
      }
    }
    for (const Vec3& p : pos)
      for (int k = 0; k < 3; ++k) positions.push_back(static_cast<float>(p[k]));
    int placed_for = -1;
    for (const CapsuleRef& r : refs) {
      if (r.hand != placed_for) {
        PlaceColliders(take, r.hand, frame, &placed);
        placed_for = r.hand;
      }
      const std::vector<Vec3>& pts = finger_points[r.hand][r.finger];
      Capsule c{pts[r.bone], pts[r.bone + 1], models[r.hand].radius(r.finger, r.bone), r.finger,
                r.bone};
      if (r.bone == 0) c.a += counting.palm_fraction_of_first_bone * (c.b - c.a);
      out.depth.push_back(
          static_cast<float>(DeepestPenetration(c, placed, counting.capsule).depth));
    }
  }
  out.json = {{"name", name},
              {"joint_names", names},
              {"parents", parents},
              {"positions", Base64Of(positions)},
              {"hand_joints", hand_joints}};
  return out;
}

absl::Status RunView(const ViewFlags& flags) {
  // The take and the synthesized motions: DIR/report.json names the take; DIR/<motion>.bvh hold
  // the output. A take file alone is shown as captured.
  std::string take_path = flags.take, db_path = flags.db;
  nlohmann::json model;  // the report's hand model and counting options, when it has them
  std::string report_path;
  std::string dir;
  const bool is_dir = fs::is_directory(flags.in);
  if (is_dir) {
    dir = flags.in;
    report_path = (fs::path(dir) / "report.json").string();
    FS_ASSIGN_OR_RETURN(const std::string text, ReadTextFile(report_path));
    const nlohmann::json report = nlohmann::json::parse(text, nullptr, false);
    if (report.is_discarded() || !report.is_object())
      return absl::InvalidArgumentError(absl::StrCat(report_path, ": not a synthesis report"));
    if (take_path.empty()) {
      if (!report.contains("source") || !report["source"].is_string())
        return absl::InvalidArgumentError(
            absl::StrCat(report_path, ": no \"source\" (the take); pass --take"));
      take_path = report["source"].get<std::string>();
    }
    if (report.contains("model") && report["model"].is_object()) model = report["model"];
    if (db_path.empty() && model.is_null() && report.contains("database") &&
        report["database"].is_string() && fs::exists(report["database"].get<std::string>()))
      db_path = report["database"].get<std::string>();
  } else {
    if (!take_path.empty()) return UsageError("--take is for a synthesis output folder");
    take_path = flags.in;
  }
  TakeLoadOptions load;
  load.geometry.distance_grid = true;  // many capsule queries: the grid screens them
  FS_ASSIGN_OR_RETURN(const Take take, LoadTake(take_path, load));
  if (take.num_frames() < 1)
    return absl::InvalidArgumentError(absl::StrCat(take_path, ": no frames"));
  std::vector<Motion> outputs(take.motions.size());
  std::vector<const Motion*> synthesized(take.motions.size()), captured(take.motions.size());
  bool any_output = false;
  for (size_t m = 0; m < take.motions.size(); ++m) {
    captured[m] = synthesized[m] = take.motions[m].motion.get();
    if (!is_dir) continue;
    const fs::path bvh = fs::path(dir) / (take.motions[m].id + ".bvh");
    if (!fs::exists(bvh)) continue;
    BvhReadOptions o;
    o.unit_scale = take.motions[m].unit_scale;
    FS_ASSIGN_OR_RETURN(outputs[m], ReadBvh(bvh.string(), o));
    const Motion& cap = *take.motions[m].motion;
    if (outputs[m].num_frames() != cap.num_frames() ||
        outputs[m].skeleton().num_joints() != cap.skeleton().num_joints()) {
      return absl::InvalidArgumentError(absl::StrCat(
          bvh.string(), ": ", outputs[m].skeleton().num_joints(), " joints and ",
          outputs[m].num_frames(), " frames, but the take's motion \"", take.motions[m].id,
          "\" has ", cap.skeleton().num_joints(), " and ", cap.num_frames(), " (another take?)"));
    }
    synthesized[m] = &outputs[m];
    any_output = true;
  }
  if (is_dir && !any_output) {
    return absl::InvalidArgumentError(
        absl::StrCat(dir, ": no <motion>.bvh of take ", take.name, " (a synthesis output?)"));
  }
  const bool show_captured = any_output && !flags.no_captured && HasCapturedFingers(take, 1.0);

  // Frames.
  const int n = take.num_frames();
  const int last = flags.last < 0 ? n - 1 : std::min(flags.last, n - 1);
  if (flags.first < 0 || flags.first > last || flags.stride < 1) {
    return UsageError(absl::StrCat("--first ", flags.first, " --last ", flags.last, " --stride ",
                                   flags.stride, ": the take has ", n, " frames"));
  }
  std::vector<int> frames;
  for (int f = flags.first; f <= last; f += flags.stride) frames.push_back(f);
  if (static_cast<int>(frames.size()) > flags.max_frames) {
    return absl::ResourceExhaustedError(
        absl::StrCat(frames.size(), " frames is more than --max-frames ", flags.max_frames,
                     ": show a range (--first/--last) or every k-th frame (--stride)"));
  }

  // Capsules and their counting as the synthesis had them: from --db, else the report's "model",
  // else the database the report names (the engine's defaults are the database's), else the
  // library's defaults.
  synth::MetricOptions metric_options;
  HandModelOptions hand_model;
  if (flags.db.empty() && !model.is_null()) {
    FS_RETURN_IF_ERROR(HandModelOptionsFromJson(model.value("hand_model", nlohmann::json::object()),
                                                report_path + ": model.hand_model", &hand_model));
    FS_RETURN_IF_ERROR(
        CorrectionOptionsFromJson(model.value("correction", nlohmann::json::object()),
                                  report_path + ": model.correction", &metric_options.counting));
  } else if (!db_path.empty()) {
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, Database::Open(db_path));
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const synth::Synthesizer> engine,
                        synth::Synthesizer::Create(db, synth::SynthesisOptions{}));
    hand_model = *engine->options().hand_model;
    metric_options.counting = *engine->options().correction;
  } else {
    std::printf(
        "note: neither the report nor a database (--db) gives the hand model, so finger capsules "
        "and their depths use the default one, not necessarily the synthesis's\n");
  }
  std::vector<HandModel> models;
  for (const TakeHand& h : take.hands) {
    FS_ASSIGN_OR_RETURN(HandModel built,
                        HandModel::Build(take.motion_of(h).skeleton(), h.resolved, hand_model));
    models.push_back(std::move(built));
  }
  const CorrectionOptions& counting = metric_options.counting;
  nlohmann::json skeletons = nlohmann::json::array();
  nlohmann::json capsules = nlohmann::json::array();
  std::vector<float> depth;
  std::vector<SceneSkeleton> parts;
  parts.push_back(BuildSkeleton(any_output ? "synthesized" : "capture", take, synthesized, models,
                                frames, 0, counting));
  if (show_captured)
    parts.push_back(BuildSkeleton("captured", take, captured, models, frames, 1, counting));
  int total_capsules = 0;
  for (const SceneSkeleton& p : parts) total_capsules += p.num_capsules;
  depth.reserve(frames.size() * total_capsules);
  for (size_t i = 0; i < frames.size(); ++i) {
    for (const SceneSkeleton& p : parts) {
      depth.insert(depth.end(), p.depth.begin() + i * p.num_capsules,
                   p.depth.begin() + (i + 1) * p.num_capsules);
    }
  }
  for (SceneSkeleton& p : parts) {
    skeletons.push_back(std::move(p.json));
    for (auto& c : p.capsules) capsules.push_back(std::move(c));
  }

  // Colliders.
  nlohmann::json colliders = nlohmann::json::array();
  for (size_t c = 0; c < take.colliders.size(); ++c) {
    const Collider& col = take.colliders[c];
    const TriangleMesh& mesh = col.geometry->mesh();
    std::vector<float> vertices;
    for (const Vec3& v : mesh.vertices)
      for (int k = 0; k < 3; ++k) vertices.push_back(static_cast<float>(v[k]));
    std::vector<std::uint32_t> faces;
    for (const Eigen::Vector3i& f : mesh.faces)
      for (int k = 0; k < 3; ++k) faces.push_back(static_cast<std::uint32_t>(f[k]));
    std::vector<float> poses;
    for (int f : frames) {
      const Iso3 p = take.ColliderPose(static_cast<int>(c), f);
      const Quat q(p.rotation());
      for (double x : {p.translation().x(), p.translation().y(), p.translation().z(), q.x(), q.y(),
                       q.z(), q.w()})
        poses.push_back(static_cast<float>(x));
    }
    colliders.push_back({{"name", col.name},
                         {"class", col.class_name},
                         {"vertices", Base64Of(vertices)},
                         {"faces", Base64Of(faces)},
                         {"poses", Base64Of(poses)}});
  }

  // Curves per hand: the output's penetration (as the report counts it) and, with captured
  // fingers, the joint-angle error.
  nlohmann::json curves = nlohmann::json::array();
  std::vector<PlacedCollider> placed;
  std::vector<Iso3> globals;
  for (size_t h = 0; h < take.hands.size(); ++h) {
    const TakeHand& hand = take.hands[h];
    const std::string side = SideName(hand.side);
    std::vector<float> pen, err;
    if (show_captured) {
      FS_ASSIGN_OR_RETURN(const synth::HandMetrics metrics,
                          synth::CompareHand(take, static_cast<int>(h), models[h],
                                             *synthesized[hand.motion], metric_options));
      for (int f : frames) {
        pen.push_back(static_cast<float>(metrics.penetration_m[f] * 1e3));
        err.push_back(static_cast<float>(metrics.angle_error_deg[f]));
      }
    } else {
      for (int f : frames) {
        synthesized[hand.motion]->GlobalTransforms(f, &globals);
        PlaceColliders(take, static_cast<int>(h), f, &placed);
        pen.push_back(
            static_cast<float>(PosePenetration(models[h], globals, placed, counting) * 1e3));
      }
    }
    curves.push_back({{"name", absl::StrCat(side, " hand penetration")},
                      {"unit", "mm"},
                      {"values", Base64Of(pen)}});
    if (!err.empty()) {
      curves.push_back({{"name", absl::StrCat(side, " hand angle error")},
                        {"unit", "deg"},
                        {"values", Base64Of(err)}});
    }
  }

  FS_ASSIGN_OR_RETURN(const Vec3 up, UpAxis(flags.up, take));
  const nlohmann::json scene = {
      {"format", "fingersynth-view"},
      {"version", 1},
      {"title", absl::StrCat(take.name, any_output ? " — synthesized fingers" : " — capture")},
      {"fps", 1.0 / (take.frame_time() * flags.stride)},
      {"num_frames", frames.size()},
      {"first_frame", frames.front()},
      {"frame_stride", flags.stride},
      {"up", {up.x(), up.y(), up.z()}},
      {"skeletons", skeletons},
      {"capsules", capsules},
      {"capsule_depth", Base64Of(depth)},
      {"colliders", colliders},
      {"curves", curves}};

  std::string template_path = flags.template_path;
  if (template_path.empty()) {
    const char* env = std::getenv("FINGERSYNTH_VIEWER_TEMPLATE");
    template_path = env != nullptr && *env ? env : FINGERSYNTH_VIEWER_TEMPLATE;
  }
  absl::StatusOr<std::string> page = ReadTextFile(template_path);
  if (!page.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("the viewer template ", template_path,
                     " is missing (built by the fingersynth_viewer "
                     "target, clients/viewer/build.sh; or pass --template): ",
                     page.status().message()));
  }
  const size_t at = page->find(kPlaceholder);
  if (at == std::string::npos || page->find(kPlaceholder, at + 1) != std::string::npos) {
    return absl::FailedPreconditionError(absl::StrCat(
        template_path, ": not a viewer template (needs ", kPlaceholder, " exactly once)"));
  }
  // "</" inside the JSON would close the script element, "<!--" could open an HTML comment.
  const std::string json =
      absl::StrReplaceAll(scene.dump(), {{"</", "<\\/"}, {"<!--", "\\u003c!--"}});
  page->replace(at, std::string(kPlaceholder).size(), json);
  std::string out = flags.out;
  if (out.empty()) {
    out = is_dir ? (fs::path(dir) / "view.html").string()
                 : (fs::path(take_path).parent_path() / (take.name + ".view.html")).string();
  }
  FS_RETURN_IF_ERROR(WriteFileAtomically(out, *page));
  std::printf("wrote %s (%zu frames, %zu skeleton%s, %zu colliders, %.1f MB)\n", out.c_str(),
              frames.size(), skeletons.size(), skeletons.size() == 1 ? "" : "s", colliders.size(),
              page->size() / 1e6);
  return absl::OkStatus();
}

// An evaluation output (`fingersynth eval --out DIR`: DIR/takes/<take>/ hold the full method's
// output per take): a page per take, and DIR/takes/index.html linking them.
absl::Status RunViewEvaluation(const ViewFlags& flags) {
  const fs::path takes = fs::path(flags.in) / "takes";
  std::vector<std::string> names;
  for (const fs::directory_entry& e : fs::directory_iterator(takes)) {
    if (e.is_directory() && fs::exists(e.path() / "report.json"))
      names.push_back(e.path().filename().string());
  }
  std::sort(names.begin(), names.end());
  if (names.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(takes.string(), ": no take output folders (an evaluation output?)"));
  }
  std::string index =
      "<!doctype html><meta charset=\"utf-8\"><title>fingersynth evaluation</title>"
      "<body style=\"font-family:sans-serif;background:#2b2b2b;color:#e6e6e6\">"
      "<h1>fingersynth evaluation: the full method's output per take</h1><ul>";
  for (const std::string& name : names) {
    ViewFlags one = flags;
    one.in = (takes / name).string();
    one.out.clear();
    FS_RETURN_IF_ERROR(RunView(one));
    absl::StrAppend(&index, "<li><a style=\"color:#f0a040\" href=\"", name, "/view.html\">", name,
                    "</a></li>");
  }
  absl::StrAppend(&index, "</ul></body>\n");
  const std::string index_path = (takes / "index.html").string();
  FS_RETURN_IF_ERROR(WriteFileAtomically(index_path, index));
  std::printf("wrote %s (%zu takes)\n", index_path.c_str(), names.size());
  return absl::OkStatus();
}

}  // namespace

void RegisterViewCommands(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "view", "Write a self-contained HTML page that plays a synthesis output (or a take)");
  static ViewFlags flags;
  cmd->add_option("in", flags.in,
                  "A synthesis output folder (fingersynth synthesize --out), an evaluation output "
                  "folder (fingersynth eval --out: a page per take), or a take .json")
      ->required();
  cmd->add_option("--take", flags.take,
                  "The take of the output folder (default: the one its report.json names)");
  cmd->add_option("--db", flags.db,
                  "The database whose hand model (capsule radii, fingertips) and penetration "
                  "counting to use (default: report.json's own record of them, else the database "
                  "it names)");
  cmd->add_option("--out", flags.out,
                  "The page (default: DIR/view.html, or <take>.view.html beside a take)");
  cmd->add_option("--first", flags.first, "First frame shown")->capture_default_str();
  cmd->add_option("--last", flags.last, "Last frame shown (-1: the take's last)")
      ->capture_default_str();
  cmd->add_option("--stride", flags.stride, "Show every k-th frame (smaller pages for long takes)")
      ->capture_default_str();
  cmd->add_option("--max-frames", flags.max_frames,
                  "Refuse pages with more frames than this (the page holds every frame's pose)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--no-captured", flags.no_captured,
                "Do not show the captured hands beside the output (shown when the take's fingers "
                "move: captured, not frozen)");
  cmd->add_option("--up", flags.up,
                  "World up axis: auto (a body's head above its root, else y), x, y, z, -x, -y, -z")
      ->capture_default_str();
  cmd->add_option("--template", flags.template_path,
                  "The viewer template (default: the build's, or $FINGERSYNTH_VIEWER_TEMPLATE)");
  cmd->callback([]() {
    const fs::path in(flags.in);
    const bool evaluation =
        fs::is_directory(in) && !fs::exists(in / "report.json") && fs::is_directory(in / "takes");
    if (evaluation && !flags.out.empty()) {
      std::exit(Fail(UsageError(
          "--out is for one page; an evaluation's pages go to DIR/takes/<take>/view.html")));
    }
    const absl::Status s = evaluation ? RunViewEvaluation(flags) : RunView(flags);
    std::exit(s.ok() ? kExitOk : Fail(s));
  });
}

}  // namespace fingersynth::cli
