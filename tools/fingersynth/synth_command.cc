// `fingersynth synthesize`: finger motion for a take from a database, in process.
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "core/bvh.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/stats.h"
#include "synth/synthesize.h"
#include "tools/fingersynth/commands.h"

namespace fingersynth::cli {
namespace {

int Fail(const absl::Status& s) {
  std::fprintf(stderr, "fingersynth: %s\n", std::string(s.message()).c_str());
  return s.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
}

absl::Status RunSynthesize(const SynthesizeFlags& flags) {
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, Database::Open(flags.db));
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const synth::Synthesizer> engine,
                      synth::Synthesizer::Create(db, flags.options));
  TakeLoadOptions load;
  load.geometry = flags.geometry;
  FS_ASSIGN_OR_RETURN(Take take, LoadTake(flags.take, load));
  std::error_code ec;
  std::filesystem::create_directories(flags.out, ec);
  if (ec) return absl::InternalError(absl::StrCat(flags.out, ": cannot create folder: ", ec.message()));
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
    const std::string path = (std::filesystem::path(flags.out) / (take.motions[m].id + ".bvh")).string();
    FS_RETURN_IF_ERROR(WriteBvh(result->motions[m], path));
    std::printf("wrote %s\n", path.c_str());
  }
  const std::string report = (std::filesystem::path(flags.out) / "report.json").string();
  FS_RETURN_IF_ERROR(WriteFileAtomically(report, result->ReportJson(take, *db)));
  std::printf("wrote %s\n", report.c_str());
  const synth::SynthesisTimes& t = result->times;
  for (const synth::HandSynthesis& h : result->hands) {
    const Summary before = Summarize(h.depth_before), after = Summarize(h.depth_after);
    std::printf("  %s hand: %zu segments, %d frames corrected; penetration max %.2f → %.2f mm, "
                "p95 %.2f → %.2f mm\n",
                SideName(h.side), h.segments.size(), h.frames_corrected, before.max * 1e3,
                after.max * 1e3, before.p95 * 1e3, after.p95 * 1e3);
  }
  const double clip = take.num_frames() * take.frame_time();
  std::printf("%d frames (%.1f s) in %.3f s: %.1f× real time (segment %.3f, search %.3f, cost %.3f, "
              "graph %.3f, combine %.3f, correct %.3f, smooth %.3f, write %.3f s)\n",
              take.num_frames(), clip, t.total, clip / t.total, t.segment, t.search, t.cost,
              t.graph, t.combine, t.correct, t.smooth, t.write);
  return absl::OkStatus();
}

}  // namespace

void RegisterSynthCommands(CLI::App& app) {
  auto* cmd = app.add_subcommand("synthesize", "Synthesize a take's finger motion from a database");
  static SynthesizeFlags flags;
  static std::string server;
  static double deadline_s = 600;
  flags.geometry.distance_grid = true;
  auto* db = cmd->add_option("--db", flags.db, "Database (fingersynth-ingest build): synthesize in process");
  auto* srv = cmd->add_option("--server", server,
                              "Or: a fingersynth-server (HOST:PORT, several comma-separated, or dns:///NAME:PORT)");
  db->excludes(srv);
  cmd->add_option("--deadline-s", deadline_s, "With --server: the call's deadline (seconds)")->capture_default_str();
  cmd->add_option("--take", flags.take, "Take JSON file (its finger channels are ignored)")->required();
  cmd->add_option("--out", flags.out, "Output folder: one BVH per hand motion file + report.json")
      ->required();
  AddSynthesisOptions(cmd, &flags);
  cmd->callback([&]() {
    if (!server.empty()) std::exit(RunRemoteSynthesize(flags, server, deadline_s));
    if (flags.db.empty()) std::exit(Fail(absl::InvalidArgumentError("synthesize needs --db or --server")));
    const absl::Status s = RunSynthesize(flags);
    std::exit(s.ok() ? 0 : Fail(s));
  });
}

void AddSynthesisOptions(CLI::App* cmd, SynthesizeFlags* f) {
  synth::SynthesisOptions& o = f->options;
  cmd->add_option("--search-k", o.search_k, "kNN candidates per input segment")->capture_default_str();
  cmd->add_option("--keep-k", o.keep_k, "Candidates kept after exact re-ranking")->capture_default_str();
  cmd->add_option("--w-position", o.cost.position, "Segment cost: wrist position weight (per m)")
      ->capture_default_str();
  cmd->add_option("--w-rotation", o.cost.rotation, "Segment cost: wrist rotation weight")
      ->capture_default_str();
  cmd->add_option("--w-correction", o.cost.correction, "Segment cost: correction weight")
      ->capture_default_str();
  cmd->add_option("--w-transition-pose", o.transition.pose, "Transition cost: pose weight")
      ->capture_default_str();
  cmd->add_option("--w-transition-velocity", o.transition.velocity,
                  "Transition cost: angular velocity weight (per rad/s)")
      ->capture_default_str();
  cmd->add_option("--blend-s", o.blend_s, "Blend length at each join (seconds)")->capture_default_str();
  cmd->add_option("--max-penetration-mm", f->max_penetration_mm,
                  "Final correction: accepted deepest penetration per frame (mm)")
      ->capture_default_str();
  cmd->add_option("--final-tolerance-mm", f->final_tolerance_mm,
                  "Final correction pushes capsules out to this depth (mm)")
      ->capture_default_str();
  cmd->add_option("--w-penetration", o.penetration_weight,
                  "Segment cost: penetration of the candidate at the input's geometry (per m)")
      ->capture_default_str();
  cmd->add_option("--probe-k", o.probe_k, "Candidates given the geometry check")->capture_default_str();
  cmd->add_option("--penetration-probes", o.penetration_probes, "Frames probed per candidate")
      ->capture_default_str();
  cmd->add_option("--average", o.average_candidates,
                  "Candidates averaged per segment (1 = the chosen one alone)")
      ->capture_default_str();
  cmd->add_flag("--average-by-path", o.average_by_path,
                "Average the candidates with the cheapest paths through them (graph min-marginals)");
  cmd->add_option("--correction-spread-s", o.correction_spread_s,
                  "Ramp each final correction in and out over this long (seconds)")
      ->capture_default_str();
  cmd->add_option("--final-refine-steps", o.final_refine_steps,
                  "Capsule-query refinement steps of the final correction")
      ->capture_default_str();
  cmd->add_option("--shrink-steps", o.shrink_steps,
                  "Final correction: bisection steps toward the mean pose (0 = push-out only)")
      ->capture_default_str();
  cmd->add_option("--max-rounds", o.max_rounds, "Smoother + correction rounds after the first correction")
      ->capture_default_str();
  cmd->add_flag("!--no-final-correction", o.final_correction, "Skip the final collision correction");
  cmd->add_flag("!--no-smooth", o.smooth, "Skip the RTS smoother");
  cmd->add_flag("!--no-graph", o.use_motion_graph, "Cheapest candidate per segment (no motion graph)");
  cmd->add_option("--grid-cell-mm", f->grid_cell_mm,
                  "Signed-distance grid cell for the take's colliders (mm); 0 = exact queries only")
      ->capture_default_str();
  cmd->parse_complete_callback([f]() {
    f->options.max_penetration_m = f->max_penetration_mm * 1e-3;
    f->options.final_tolerance_m = f->final_tolerance_mm * 1e-3;
    f->geometry.distance_grid = f->grid_cell_mm > 0;
    if (f->grid_cell_mm > 0) f->geometry.grid.cell_m = f->grid_cell_mm * 1e-3;
  });
}

}  // namespace fingersynth::cli
