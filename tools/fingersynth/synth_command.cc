// `fingersynth synthesize`: finger motion for a take from a database, in process.
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "core/bvh.h"
#include "core/file_io.h"
#include "core/gltf.h"
#include "core/progress.h"
#include "core/stats.h"
#include "core/take_infer.h"
#include "synth/option_table.h"
#include "synth/synthesize.h"
#include "tools/fingersynth/commands.h"

namespace fingersynth::cli {
namespace {

absl::Status RunSynthesize(const SynthesizeFlags& flags) {
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, Database::Open(flags.db));
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const synth::Synthesizer> engine,
                      synth::Synthesizer::Create(db, flags.options));
  TakeLoadOptions load;
  load.geometry = flags.geometry;
  FS_ASSIGN_OR_RETURN(Take take, LoadTake(flags.take, load));
  std::error_code ec;
  std::filesystem::create_directories(flags.out, ec);
  if (ec)
    return absl::InternalError(absl::StrCat(flags.out, ": cannot create folder: ", ec.message()));
  absl::StatusOr<synth::SynthesisResult> result;
  {
    Progress progress(absl::StrCat("synthesize ", take.name), 1000);
    result = engine->Run(take, [&](const char* stage, double fraction) {
      progress.Update(static_cast<long>(fraction * 1000), stage);
    });
    progress.Finish();
  }
  if (!result.ok()) return result.status();
  for (size_t m = 0; m < take.motions.size(); ++m) {
    bool has_hand = false;
    for (const TakeHand& h : take.hands) has_hand = has_hand || h.motion == static_cast<int>(m);
    if (!has_hand) continue;
    FS_ASSIGN_OR_RETURN(const std::string path,
                        FileInFolder(flags.out, take.motions[m].id, ".bvh", "motion id"));
    FS_RETURN_IF_ERROR(WriteBvh(result->motions[m], path));
    std::printf("wrote %s\n", path.c_str());
  }
  FS_RETURN_IF_ERROR(WriteSynthesisGlb(take, result->motions, flags.out));
  const std::string report = (std::filesystem::path(flags.out) / "report.json").string();
  FS_RETURN_IF_ERROR(WriteFileAtomically(report, result->ReportJson(take, *db)));
  std::printf("wrote %s\n", report.c_str());
  const synth::SynthesisTimes& t = result->times;
  for (const synth::HandSynthesis& h : result->hands) {
    const Summary before = Summarize(h.depth_before), after = Summarize(h.depth_after);
    std::printf(
        "  %s hand: %zu segments, %d frames corrected; penetration max %.2f → %.2f mm, "
        "p95 %.2f → %.2f mm\n",
        SideName(h.side), h.segments.size(), h.frames_corrected, before.max * 1e3, after.max * 1e3,
        before.p95 * 1e3, after.p95 * 1e3);
  }
  const double clip = take.num_frames() * take.frame_time();
  std::printf(
      "%d frames (%.1f s) in %.3f s: %.1f× real time (segment %.3f, search %.3f, cost %.3f, "
      "graph %.3f, combine %.3f, correct %.3f, smooth %.3f, write %.3f s)\n",
      take.num_frames(), clip, t.total, clip / t.total, t.segment, t.search, t.cost, t.graph,
      t.combine, t.correct, t.smooth, t.write);
  return absl::OkStatus();
}

// --bvh: the take inferred from the clip and the objects (core/take_infer.h), written to
// OUT/<stem>.take.json; flags->take then names it.
struct BvhFlags {
  std::string bvh, hand_side;
  double unit_scale = 0;               // 0: inferred
  double hand_length_m = 0;            // 0: from the forearm (core/graft.h)
  std::vector<double> palm_normal[2];  // per side (0 left): x y z in the clip's rest frame
  std::string server;                  // grafting's rigs come from here without --db
  double deadline_s = 600;
  std::vector<std::string> objects, tracks, classes;
  std::vector<double> object_units;  // the i-th object's mesh unit (default: the clip's)
};

absl::Status InferTakeFile(const BvhFlags& b, SynthesizeFlags* flags) {
  InferTakeOptions o;
  o.bvh = b.bvh;
  if (b.unit_scale != 0) o.unit_scale = b.unit_scale;
  if (!b.hand_side.empty()) {
    absl::StatusOr<Side> side = ParseSide(b.hand_side);
    if (!side.ok()) return AsUsage(side.status(), "--hand-side");
    o.hand_side = *side;
  }
  if (b.classes.size() != b.objects.size() || b.tracks.size() > b.objects.size() ||
      b.object_units.size() > b.objects.size()) {
    return UsageError(absl::StrCat("--bvh: every --object needs its --object-class (",
                                   b.objects.size(), " objects, ", b.classes.size(),
                                   " classes) and at most one --object-track (", b.tracks.size(),
                                   " tracks; \"static\" for an object that does not move)"));
  }
  for (size_t i = 0; i < b.objects.size(); ++i) {
    InferObject obj;
    obj.mesh = b.objects[i];
    obj.class_name = b.classes[i];
    if (i < b.tracks.size() && b.tracks[i] != "static") obj.track = b.tracks[i];
    if (i < b.object_units.size()) obj.unit_scale = b.object_units[i];
    o.objects.push_back(obj);
  }
  if (b.hand_length_m != 0) o.graft.hand_length_m = b.hand_length_m;
  for (int s = 0; s < 2; ++s) {
    if (b.palm_normal[s].empty()) continue;
    const std::string flag = s == 0 ? "--left-palm-normal" : "--right-palm-normal";
    const Vec3 n(b.palm_normal[s][0], b.palm_normal[s][1], b.palm_normal[s][2]);
    if (!n.allFinite() || !(n.norm() > 0)) {
      return UsageError(
          absl::StrCat(flag, ": the palm normal must be a finite, non-zero direction"));
    }
    o.palm_normals[s] = n.normalized();
  }
  // Wrists without fingers get the database's hand rig of their shape: from the database file, or
  // from the server's GetDatabaseInfo.
  if (flags->db.empty() && !b.server.empty()) {
    FS_ASSIGN_OR_RETURN(o.graft_rigs, RemoteGraftRigs(b.server, b.deadline_s));
  } else if (!flags->db.empty()) {
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, Database::Open(flags->db));
    for (const DbHand& h : db->contents().hands) {
      if (!h.present) continue;
      PutGraftRig(RigOf(h), &o.graft_rigs);
    }
  }
  const std::string stem = std::filesystem::path(b.bvh).stem().string();
  std::error_code ec;
  const bool existed = std::filesystem::exists(flags->out, ec);
  std::filesystem::create_directories(flags->out, ec);
  if (ec) {
    return absl::InternalError(absl::StrCat(flags->out, ": cannot create folder: ", ec.message()));
  }
  o.grafted_bvh = (std::filesystem::path(flags->out) / (stem + ".grafted.bvh")).string();
  absl::StatusOr<InferredTake> inferred = InferTake(o);
  if (!inferred.ok()) {
    // A refused clip leaves no folder behind that it made (remove() keeps one with files in it).
    if (!existed) std::filesystem::remove(flags->out, ec);
    return inferred.status();
  }
  flags->take = (std::filesystem::path(flags->out) / (inferred->name + ".take.json")).string();
  FS_RETURN_IF_ERROR(WriteFileAtomically(flags->take, inferred->json));
  for (const std::string& note : inferred->notes) std::printf("  %s\n", note.c_str());
  std::printf("wrote %s (the take inferred from %s)\n", flags->take.c_str(), b.bvh.c_str());
  return absl::OkStatus();
}

}  // namespace

absl::Status WriteSynthesisGlb(const Take& take, const std::vector<Motion>& motions,
                               const std::string& out_dir) {
  std::vector<const Motion*> outputs(take.motions.size(), nullptr);
  for (size_t m = 0; m < take.motions.size() && m < motions.size(); ++m) {
    for (const TakeHand& h : take.hands) {
      if (h.motion == static_cast<int>(m)) outputs[m] = &motions[m];
    }
  }
  FS_ASSIGN_OR_RETURN(const std::string path,
                      FileInFolder(out_dir, take.name, ".glb", "take name"));
  FS_RETURN_IF_ERROR(WriteGlb(GltfClipOfTake(take, outputs), path));
  std::printf("wrote %s\n", path.c_str());
  return absl::OkStatus();
}

void RegisterSynthCommands(CLI::App& app) {
  auto* cmd = app.add_subcommand("synthesize", "Synthesize a take's finger motion from a database");
  static SynthesizeFlags flags;
  static std::string server;
  static double deadline_s = 600;
  auto* db = cmd->add_option("--db", flags.db,
                             "Database (fingersynth-ingest build): synthesize in process");
  auto* srv = cmd->add_option(
      "--server", server,
      "Or: a fingersynth-server (HOST:PORT, several comma-separated, or dns:///NAME:PORT)");
  db->excludes(srv);
  cmd->add_option("--deadline-s", deadline_s, "With --server: the call's deadline (seconds)")
      ->capture_default_str();
  static BvhFlags bvh;
  auto* take =
      cmd->add_option("--take", flags.take, "Take JSON file (its finger channels are ignored)");
  auto* clip = cmd->add_option("--bvh", bvh.bvh,
                               "Or: a BVH clip; the take is inferred (hands, unit, the --object "
                               "colliders) and written to OUT/<stem>.take.json");
  take->excludes(clip);
  cmd->add_option("--unit-scale", bvh.unit_scale,
                  "With --bvh: metres per file unit (default: inferred from the hand's length)");
  cmd->add_option("--hand-side", bvh.hand_side,
                  "With --bvh: the side of a one-hand clip whose joint names carry none")
      ->check(CLI::IsMember({"left", "right"}));
  cmd->add_option(
      "--hand-length-m", bvh.hand_length_m,
      "With --bvh, for grafted hands: wrist to the middle finger's last joint (default: "
      "0.64 × the forearm)");
  cmd->add_option("--left-palm-normal", bvh.palm_normal[0],
                  "With --bvh, for a grafted left hand: the direction its palm faces in the "
                  "clip's rest pose, X Y Z (default: the body's down, or toward the body's axis "
                  "for hanging arms)")
      ->expected(3);
  cmd->add_option("--right-palm-normal", bvh.palm_normal[1],
                  "With --bvh, for a grafted right hand: as --left-palm-normal")
      ->expected(3);
  cmd->add_option("--object", bvh.objects, "With --bvh: a collider mesh (repeat per object)");
  cmd->add_option("--object-track", bvh.tracks,
                  "With --bvh: the i-th object's root-only motion BVH, or \"static\"");
  cmd->add_option("--object-class", bvh.classes, "With --bvh: the i-th object's collider class");
  cmd->add_option("--object-unit-scale", bvh.object_units,
                  "With --bvh: the i-th object's mesh unit, metres per unit (default: the clip's)");
  cmd->add_option("--out", flags.out,
                  "Output folder: one BVH per hand motion file, <take>.glb (glTF: every motion "
                  "and the colliders) and report.json")
      ->required();
  AddSynthesisOptions(cmd, &flags);
  cmd->callback([&]() {
    if (flags.take.empty() && bvh.bvh.empty())
      std::exit(Fail(UsageError("synthesize needs --take or --bvh")));
    if (!bvh.bvh.empty()) {
      bvh.server = server;
      bvh.deadline_s = deadline_s;
      const absl::Status inferred = InferTakeFile(bvh, &flags);
      if (!inferred.ok()) std::exit(Fail(inferred));
    } else if (!bvh.objects.empty() || !bvh.tracks.empty() || !bvh.classes.empty() ||
               !bvh.object_units.empty() || bvh.unit_scale != 0 || !bvh.hand_side.empty() ||
               bvh.hand_length_m != 0 || !bvh.palm_normal[0].empty() ||
               !bvh.palm_normal[1].empty()) {
      std::exit(
          Fail(UsageError("--object, --object-track, --object-class, --unit-scale, --hand-side, "
                          "--hand-length-m and --left/right-palm-normal need --bvh")));
    }
    if (!server.empty()) std::exit(RunRemoteSynthesize(flags, server, deadline_s));
    if (flags.db.empty()) std::exit(Fail(UsageError("synthesize needs --db or --server")));
    const absl::Status s = RunSynthesize(flags);
    std::exit(s.ok() ? 0 : Fail(s));
  });
}

void AddSynthesisOptions(CLI::App* cmd, SynthesizeFlags* f) {
  // One flag per row of synth/option_table.h: its name, help, unit and range come from the table,
  // its default from SynthesisOptions{}. A flag in another unit than the engine's (mm for m) is
  // parsed into flag_values and converted once parsing is complete.
  const auto table = synth::OptionTable();
  f->flag_values.assign(table.size(), 0.0);
  synth::SynthesisOptions& o = f->options;
  for (size_t i = 0; i < table.size(); ++i) {
    const synth::OptionSpec& s = table[i];
    const std::string help = s.FlagHelp();
    switch (s.type) {
      case synth::OptionType::kInt:
        cmd->add_option(s.flag, *s.Int(o), help)->capture_default_str();
        break;
      case synth::OptionType::kDouble:
        if (s.flag_scale == 1) {
          cmd->add_option(s.flag, *s.Double(o), help)->capture_default_str();
        } else {
          f->flag_values[i] = *s.Double(o) / s.flag_scale;
          cmd->add_option(s.flag, f->flag_values[i], help)->capture_default_str();
        }
        break;
      case synth::OptionType::kBool: {
        // "--no-x" clears a true default; "--x" sets a false one.
        const bool negated = std::string(s.flag).rfind("--no-", 0) == 0;
        cmd->add_flag(negated ? std::string("!") + s.flag : std::string(s.flag), *s.Bool(o), help);
        break;
      }
      case synth::OptionType::kString: {
        std::vector<std::string> choices(s.choices().begin(), s.choices().end());
        cmd->add_option(s.flag, *s.String(o), help)
            ->check(CLI::IsMember(choices))
            ->capture_default_str();
        break;
      }
    }
  }
  cmd->parse_complete_callback([f, cmd]() {
    const auto rows = synth::OptionTable();
    for (size_t i = 0; i < rows.size(); ++i) {
      const synth::OptionSpec& s = rows[i];
      if (s.type == synth::OptionType::kDouble && s.flag_scale != 1 && cmd->count(s.flag) > 0) {
        *s.Double(f->options) = f->flag_values[i] * s.flag_scale;
      }
    }
    const double cell = f->options.collider_grid_cell_m;
    f->geometry.distance_grid = cell > 0;
    if (cell > 0) f->geometry.grid.cell_m = cell;
    // A value out of its range, or options that contradict each other, are usage errors (exit 2)
    // found before any file is read.
    if (const absl::Status v = f->options.Validate(); !v.ok())
      throw CLI::ValidationError("synthesis options: " + std::string(v.message()));
  });
}

}  // namespace fingersynth::cli
