// `fingersynth eval`: the evaluation protocol of ../shared/DESIGN.md (synth/evaluate.h) with its
// outputs: results.json, results.csv, results.md and one SVG figure per take.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <thread>

#include "absl/strings/str_join.h"
#include "core/bvh.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "ingest/build.h"
#include "ingest/manifest.h"
#include "synth/evaluate.h"
#include "synth/method.h"
#include "synth/protocol.h"
#include "tools/fingersynth/commands.h"
#include "tools/fingersynth/svg_plot.h"

namespace fingersynth::cli {
namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a) {
  return std::chrono::duration<double>(Clock::now() - a).count();
}

struct EvalFlags {
  SynthesizeFlags synth;
  std::string manifest;
  bool leave_one_out = false;
  std::string split;  // with --manifest: build from the other takes, evaluate this split
  std::vector<std::string> takes;
  std::string out;
  int jobs = 0;
  double contact_mm = 5.0;
  std::vector<std::string> methods;  // subset of StandardMethods (default all)
  bool unseen_class = false;
  std::vector<std::string> select;  // "name=v1,v2,…", nested selection
  int max_grid = 64;
};

nlohmann::json SummaryJson(const synth::MetricSummary& s) {
  return {{"frames", s.frames},
          {"angle_error_deg", s.angle_error_deg},
          {"fingertip_error_mm", s.fingertip_error_mm},
          {"fingertip_error_pct_of_hand", s.fingertip_error_pct},
          {"bone_direction_error_deg", s.bone_direction_error_deg},
          {"penetration_mean_mm", s.penetration_mean_mm},
          {"penetration_p95_mm", s.penetration_p95_mm},
          {"penetration_max_mm", s.penetration_max_mm},
          {"frames_over_1mm_pct", s.frames_over_pct},
          {"capture_penetration_mean_mm", s.capture_penetration_mean_mm},
          {"capture_penetration_p95_mm", s.capture_penetration_p95_mm},
          {"capture_penetration_max_mm", s.capture_penetration_max_mm},
          {"contact_precision", s.contact_precision},
          {"contact_recall", s.contact_recall},
          {"contact_precision_by_finger", s.finger_precision},
          {"contact_recall_by_finger", s.finger_recall},
          {"contact_miss_fraction_by_output_clearance", s.miss_fraction},
          {"jerk", s.jerk},
          {"capture_jerk", s.capture_jerk},
          {"jerk_ratio", s.jerk_ratio},
          {"speed_deg_s", s.speed_deg_s},
          {"capture_speed_deg_s", s.capture_speed_deg_s},
          {"speed_ratio", s.speed_ratio}};
}

const char* Colour(const std::string& method) {
  if (method == "full") return "#1f77b4";
  if (method == "no_correction") return "#17becf";
  if (method == "no_contact") return "#e377c2";
  if (method == "no_ensemble") return "#8c564b";
  if (method == "nearest") return "#ff7f0e";
  if (method == "no_graph") return "#bcbd22";
  if (method == "jhs12") return "#2ca02c";
  if (method == "mean_pose") return "#7f7f7f";
  return "#9467bd";
}

// Per-frame series of a method over its hands: mean angle error, deepest penetration (mm).
void Series(const synth::MethodResult& m, std::vector<double>* angle, std::vector<double>* pen,
            std::vector<double>* capture_pen) {
  const int F = m.hands.empty() ? 0 : m.hands.front().frames;
  angle->assign(F, 0);
  pen->assign(F, 0);
  if (capture_pen) capture_pen->assign(F, 0);
  for (const synth::HandMetrics& h : m.hands) {
    for (int t = 0; t < F && t < h.frames; ++t) {
      (*angle)[t] += h.angle_error_deg[t] / m.hands.size();
      (*pen)[t] = std::max((*pen)[t], h.penetration_m[t] * 1e3);
      if (capture_pen)
        (*capture_pen)[t] = std::max((*capture_pen)[t], h.capture_penetration_m[t] * 1e3);
    }
  }
}

std::string TakePlot(const synth::TakeEvaluation& ev) {
  PlotPanel angle{"finger joint angle error vs the capture", "degrees", {}, 0, -1};
  PlotPanel pen{"deepest finger-capsule penetration", "mm", {}, 0, 1.0};
  std::vector<double> cap;
  for (const synth::MethodResult& m : ev.methods) {
    std::vector<double> a, p;
    Series(m, &a, &p, cap.empty() ? &cap : nullptr);
    angle.series.push_back({m.method, Colour(m.method), a});
    if (m.method == "full" || m.method == "no_correction")
      pen.series.push_back({m.method, Colour(m.method), p});
  }
  pen.series.push_back({"capture", "#d62728", cap});
  return SvgPlot("fingersynth eval: " + ev.take, {angle, pen}, ev.frame_time);
}

// Per-frame figures of every method and hand, long format (one row per frame × hand × method),
// for analysis beyond the plots.
std::string FramesCsv(const synth::TakeEvaluation& ev) {
  std::string csv =
      "frame,time_s,hand,side,method,angle_error_deg,fingertip_error_mm,penetration_mm,"
      "capture_penetration_mm\n";
  char b[256];
  for (const synth::MethodResult& m : ev.methods) {
    for (size_t h = 0; h < m.hands.size(); ++h) {
      const synth::HandMetrics& hm = m.hands[h];
      const char* side = h < m.sides.size() ? SideName(m.sides[h]) : "";
      for (int t = 0; t < hm.frames; ++t) {
        std::snprintf(b, sizeof b, "%d,%.5f,%zu,%s,%s,%.4f,%.3f,%.4f,%.4f\n", t, t * ev.frame_time,
                      h, side, m.method.c_str(), hm.angle_error_deg[t], hm.fingertip_error_mm[t],
                      hm.penetration_m[t] * 1e3, hm.capture_penetration_m[t] * 1e3);
        csv += b;
      }
    }
  }
  return csv;
}

// The folds' nested selections as a Markdown section ("" without selection).
std::string SelectionMarkdown(const nlohmann::json& folds) {
  std::string md;
  for (const nlohmann::json& f : folds) {
    if (!f.contains("selection")) continue;
    if (md.empty()) {
      md = "\n## Nested selection\n\nPer fold and method, the grid point with the lowest pooled "
           "angle error on the inner leave-one-out of the fold's training takes (the test take "
           "never seen).\n\n| fold (test) | method | chosen | inner angle error per point (°) "
           "|\n|---|---|---|---|\n";
    }
    std::vector<std::string> tests = f["test_takes"].get<std::vector<std::string>>();
    for (const nlohmann::json& sel : f["selection"]) {
      std::string scores;
      const auto& grid = sel["grid"];
      const auto& inner = sel["inner_angle_error_deg"];
      for (size_t g = 0; g < grid.size(); ++g) {
        char b[64];
        std::snprintf(b, sizeof b, "%.3f", inner[g].get<double>());
        absl::StrAppend(&scores, g ? "; " : "", grid[g].get<std::string>(), ": ", b);
      }
      md += absl::StrCat("| ", absl::StrJoin(tests, ", "), " | ", sel["method"].get<std::string>(),
                         " | ", sel["chosen"].dump(), " | ", scores, " |\n");
    }
  }
  return md;
}

absl::Status WriteOutputs(const EvalFlags& flags, const std::string& mode,
                          const std::vector<synth::TakeEvaluation>& takes,
                          const nlohmann::json& protocol, double wall) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(fs::path(flags.out) / "plots", ec);
  if (ec)
    return absl::InternalError(absl::StrCat(flags.out, ": cannot create folder: ", ec.message()));
  const auto overall = synth::PoolMethods(takes);
  nlohmann::json j;
  j["mode"] = mode;
  j["wall_seconds"] = wall;
  j["contact_distance_mm"] = flags.contact_mm;
  j["unseen_class"] = flags.unseen_class;
  j["select"] = flags.select;
  if (!protocol.is_null()) j["folds"] = protocol;
  j["takes"] = nlohmann::json::array();
  std::string csv =
      "take,method,frames,angle_error_deg,fingertip_error_mm,penetration_mean_mm,"
      "penetration_p95_mm,penetration_max_mm,frames_over_1mm_pct,capture_penetration_p95_mm,"
      "capture_penetration_max_mm,contact_precision,contact_recall,jerk_ratio,speed_ratio,"
      "synthesis_s,frames_per_s\n";
  auto row = [&](const std::string& take, const std::string& method, const synth::MetricSummary& s,
                 double secs) {
    char b[512];
    std::snprintf(
        b, sizeof b,
        "%s,%s,%d,%.4f,%.3f,%.4f,%.4f,%.4f,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.1f\n",
        take.c_str(), method.c_str(), s.frames, s.angle_error_deg, s.fingertip_error_mm,
        s.penetration_mean_mm, s.penetration_p95_mm, s.penetration_max_mm, s.frames_over_pct,
        s.capture_penetration_p95_mm, s.capture_penetration_max_mm, s.contact_precision,
        s.contact_recall, s.jerk_ratio, s.speed_ratio, secs, secs > 0 ? s.frames / secs : 0.0);
    csv += b;
  };
  std::map<std::string, double> method_seconds;
  for (const synth::TakeEvaluation& ev : takes) {
    // Take names and motion ids name files under --out.
    FS_RETURN_IF_ERROR(FileInFolder(flags.out, ev.take, "", "take name").status());
    nlohmann::json tj{{"take", ev.take}, {"frames", ev.frames}, {"fps", 1.0 / ev.frame_time}};
    tj["methods"] = nlohmann::json::array();
    for (const synth::MethodResult& m : ev.methods) {
      tj["methods"].push_back({{"method", m.method},
                               {"summary", SummaryJson(m.summary)},
                               {"seconds", synth::SynthesisTimesJson(m.times)},
                               {"output_hash", m.output_hash},
                               {"report_hash", m.report_hash}});
      row(ev.take, m.method, m.summary, m.times.total);
      method_seconds[m.method] += m.times.total;
      if (m.method == "full" && !m.report_json.empty()) {
        FS_RETURN_IF_ERROR(WriteFileAtomically(
            (fs::path(flags.out) / "plots" / (ev.take + ".report.json")).string(), m.report_json));
        // The full method's output as a synthesis output folder (`fingersynth view` plays it).
        const fs::path dir = fs::path(flags.out) / "takes" / ev.take;
        fs::create_directories(dir, ec);
        if (ec)
          return absl::InternalError(absl::StrCat(dir.string(), ": cannot create: ", ec.message()));
        for (const auto& [id, motion] : m.outputs) {
          FS_ASSIGN_OR_RETURN(const std::string path,
                              FileInFolder(dir.string(), id, ".bvh", "motion id"));
          FS_RETURN_IF_ERROR(WriteBvh(motion, path));
        }
        FS_RETURN_IF_ERROR(WriteFileAtomically((dir / "report.json").string(), m.report_json));
      }
    }
    j["takes"].push_back(std::move(tj));
    FS_RETURN_IF_ERROR(WriteFileAtomically(
        (fs::path(flags.out) / "plots" / (ev.take + ".svg")).string(), TakePlot(ev)));
    FS_RETURN_IF_ERROR(WriteFileAtomically(
        (fs::path(flags.out) / "plots" / (ev.take + ".frames.csv")).string(), FramesCsv(ev)));
  }
  j["overall"] = nlohmann::json::array();
  for (const auto& [method, s] : overall) {
    j["overall"].push_back({{"method", method},
                            {"summary", SummaryJson(s)},
                            {"synthesis_seconds", method_seconds[method]}});
    row("ALL", method, s, method_seconds[method]);
  }
  // The acceptance checks, computed (not asserted) so the table says where we stand.
  const synth::MetricSummary* full = nullptr;
  const synth::MetricSummary* no_corr = nullptr;
  for (const auto& [method, s] : overall) {
    if (method == "full") full = &s;
    if (method == "no_correction") no_corr = &s;
  }
  nlohmann::json checks = nlohmann::json::array();
  std::string md = "# fingersynth eval (" + mode + ")\n\n";
  md +=
      "| method | angle error (°) | bone direction error (°) | fingertip error (mm / % of hand) | "
      "penetration mean / p95 / "
      "max (mm) | "
      "frames > 1 mm | contact P / R | jerk ÷ capture | speed ÷ capture | synthesis (s) |\n";
  md += "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  char b[512];
  for (const auto& [method, s] : overall) {
    std::snprintf(b, sizeof b,
                  "| %s | %.2f | %.2f | %.1f / %.2f | %.2f / %.2f / %.2f | %.2f %% | %.2f / %.2f | "
                  "%.2f | %.2f | %.1f |\n",
                  method.c_str(), s.angle_error_deg, s.bone_direction_error_deg,
                  s.fingertip_error_mm, s.fingertip_error_pct, s.penetration_mean_mm,
                  s.penetration_p95_mm, s.penetration_max_mm, s.frames_over_pct,
                  s.contact_precision, s.contact_recall, s.jerk_ratio, s.speed_ratio,
                  method_seconds[method]);
    md += b;
  }
  if (!overall.empty()) {
    const synth::MetricSummary& c = overall.front().second;
    std::snprintf(
        b, sizeof b, "| (capture itself) | 0 | 0 | 0 | %.2f / %.2f / %.2f | | 1 / 1 | 1 | 1 | |\n",
        c.capture_penetration_mean_mm, c.capture_penetration_p95_mm, c.capture_penetration_max_mm);
    md += b;
  }
  if (full != nullptr) {
    md += "\n## Checks\n\n";
    auto check = [&](const std::string& what, bool ok, const std::string& detail) {
      checks.push_back({{"check", what}, {"pass", ok}, {"detail", detail}});
      md += absl::StrCat("- [", ok ? "x" : " ", "] ", what, ": ", detail, "\n");
    };
    for (const auto& [method, s] : overall) {
      // The ablations are reported below, not checked: they are parts of the method, not baselines.
      if (method == "full" || method == "no_contact" || method == "no_ensemble" ||
          method == "no_correction" || method == "no_graph")
        continue;
      std::snprintf(b, sizeof b, "%.3f° vs %.3f°", full->angle_error_deg, s.angle_error_deg);
      check("full beats " + method + " on angle error", full->angle_error_deg < s.angle_error_deg,
            b);
      if (method != "mean_pose") continue;
      // The rig-independent pair (cross-rig evaluation: issue 15).
      std::snprintf(b, sizeof b, "%.3f° vs %.3f°", full->bone_direction_error_deg,
                    s.bone_direction_error_deg);
      check("full beats mean_pose on bone directions",
            full->bone_direction_error_deg < s.bone_direction_error_deg, b);
      std::snprintf(b, sizeof b, "%.3f %% vs %.3f %% of the hand's length",
                    full->fingertip_error_pct, s.fingertip_error_pct);
      check("full beats mean_pose on fingertips", full->fingertip_error_pct < s.fingertip_error_pct,
            b);
    }
    std::snprintf(b, sizeof b, "precision %.2f, recall %.2f", full->contact_precision,
                  full->contact_recall);
    check("contact precision and recall ≥ 0.5",
          full->contact_precision >= 0.5 && full->contact_recall >= 0.5, b);
    if (no_corr != nullptr) {
      const double cost = full->angle_error_deg - no_corr->angle_error_deg;
      std::snprintf(b, sizeof b, "%+.2f° (%.2f° → %.2f°)", cost, no_corr->angle_error_deg,
                    full->angle_error_deg);
      check("final correction costs ≤ 1° of angle error", cost <= 1.0, b);
    }
    std::snprintf(b, sizeof b, "max %.3f mm", full->penetration_max_mm);
    check("output max penetration ≤ 1 mm on every frame", full->penetration_max_mm <= 1.0 + 1e-9,
          b);
    std::snprintf(b, sizeof b, "%.2f×", full->jerk_ratio);
    check("jerk ≤ 1.5× the capture's", full->jerk_ratio <= 1.5, b);
    for (const auto& [method, s] : overall) {
      if (method != "no_graph") continue;
      std::snprintf(b, sizeof b, "%.3f° with the graph vs %.3f° without (%+.3f°)",
                    full->angle_error_deg, s.angle_error_deg,
                    full->angle_error_deg - s.angle_error_deg);
      md += absl::StrCat("- ablation (reported, not a check): the motion graph: ", b, "\n");
      j["ablations"]["motion_graph_deg"] = full->angle_error_deg - s.angle_error_deg;
    }
  }
  j["checks"] = checks;
  md +=
      "\n## Per take (full method)\n\n| take | frames | angle error (°) | fingertip (mm) | max "
      "penetration (mm) | "
      "capture max penetration (mm) | contact P / R | jerk ÷ capture | frames/s | step 7 rounds "
      "(max) | frames corrected again | fallback fingers |\n"
      "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const synth::TakeEvaluation& ev : takes) {
    for (const synth::MethodResult& m : ev.methods) {
      if (m.method != "full") continue;
      const synth::MetricSummary& s = m.summary;
      // Step 7's work, from the synthesis report: rounds (the most of any hand, "*" when one
      // stopped at max_rounds over the limit), frames changed again after the first pass and
      // fingers restarted from a fallback pose (summed over the hands).
      int rounds = 0, again = 0, fallbacks = 0;
      bool capped = false;
      const nlohmann::json report = nlohmann::json::parse(m.report_json, nullptr, false);
      if (report.is_object() && report.contains("hands")) {
        for (const nlohmann::json& h : report["hands"]) {
          rounds = std::max(rounds, h.value("rounds", 0));
          again += h.value("frames_multi_round", 0);
          fallbacks += h.value("fallback_fingers", 0);
          capped = capped || h.value("max_rounds_reached", false);
        }
      }
      std::snprintf(
          b, sizeof b,
          "| %s | %d | %.2f | %.1f | %.2f | %.2f | %.2f / %.2f | %.2f | %.0f | %d%s | %d | "
          "%d |\n",
          ev.take.c_str(), ev.frames, s.angle_error_deg, s.fingertip_error_mm, s.penetration_max_mm,
          s.capture_penetration_max_mm, s.contact_precision, s.contact_recall, s.jerk_ratio,
          m.times.total > 0 ? ev.frames / m.times.total : 0.0, rounds, capped ? "*" : "", again,
          fallbacks);
      md += b;
    }
  }
  if (!protocol.is_null()) md += SelectionMarkdown(protocol);
  md +=
      "\nPlots: `plots/<take>.svg`; per-frame figures: `plots/<take>.frames.csv`; reports of the "
      "full method: `plots/<take>.report.json`.\n";
  FS_RETURN_IF_ERROR(
      WriteFileAtomically((fs::path(flags.out) / "results.json").string(), j.dump(2)));
  FS_RETURN_IF_ERROR(WriteFileAtomically((fs::path(flags.out) / "results.csv").string(), csv));
  FS_RETURN_IF_ERROR(WriteFileAtomically((fs::path(flags.out) / "results.md").string(), md));
  std::printf("%s", md.c_str());
  std::printf("\nwrote %s/results.{json,csv,md} and %s/plots/\n", flags.out.c_str(),
              flags.out.c_str());
  return absl::OkStatus();
}

absl::Status RunEval(EvalFlags flags) {
  const auto t_start = Clock::now();
  synth::MetricOptions metrics;
  metrics.contact_distance_m = flags.contact_mm * 1e-3;
  // The misses are binned at 2× and 4× the contact distance (10 and 20 mm at the default 5 mm).
  if (metrics.contact_distance_m > 0) {
    metrics.contact_miss_bins_m = {2 * metrics.contact_distance_m, 4 * metrics.contact_distance_m};
  }
  // --methods: any methods of the table (synth/method.h); default: those of the evaluation.
  std::vector<synth::Method> methods;
  if (flags.methods.empty()) {
    methods = synth::StandardMethods(flags.synth.options);
  }
  for (const std::string& name : flags.methods) {
    FS_ASSIGN_OR_RETURN(const synth::MethodSpec* spec,
                        WithContext(synth::FindMethod(name), "eval --methods"));
    methods.push_back({spec->name, flags.synth.options});
    methods.back().options.method = spec->name;
  }
  synth::ProtocolOptions protocol;
  protocol.unseen_class = flags.unseen_class;
  protocol.max_grid = flags.max_grid;
  protocol.jobs = flags.jobs > 0
                      ? flags.jobs
                      : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  protocol.metrics = metrics;
  for (const std::string& text : flags.select) {
    FS_ASSIGN_OR_RETURN(synth::SelectionParam p, synth::ParseSelection(text));
    protocol.select.push_back(std::move(p));
  }
  MeshCache cache;
  TakeLoadOptions load;
  load.mesh_cache = &cache;
  load.geometry = flags.synth.geometry;
  std::vector<synth::TakeEvaluation> results;
  std::string mode;
  nlohmann::json protocol_json;
  if (!flags.manifest.empty()) {
    FS_ASSIGN_OR_RETURN(ingest::Manifest manifest, ingest::LoadManifest(flags.manifest));
    // Every take of the manifest (the folds need their names and classes, the selection their
    // captures); the split's or all of them are tested.
    std::vector<Take> takes;
    std::vector<int> test;
    for (const ingest::ManifestTake& mt : manifest.takes) {
      FS_ASSIGN_OR_RETURN(Take t, ingest::LoadManifestTake(manifest, mt, load));
      if (flags.leave_one_out || mt.split == flags.split)
        test.push_back(static_cast<int>(takes.size()));
      takes.push_back(std::move(t));
    }
    if (test.empty()) {
      return UsageError(absl::StrCat(flags.manifest, ": no takes in split \"", flags.split, "\""));
    }
    const std::vector<synth::ProtocolTake> ptakes = synth::ProtocolTakes(takes);
    std::vector<synth::Fold> folds;
    if (flags.leave_one_out) {
      mode = "leave-one-take-out, " + manifest.name;
      folds = synth::LeaveOneOutFolds(ptakes, flags.unseen_class);
    } else {
      mode = "split " + flags.split + ", " + manifest.name;
      folds = {synth::SplitFold(ptakes, test, flags.unseen_class)};
    }
    if (flags.unseen_class) mode += ", unseen class";
    if (!protocol.select.empty()) mode += ", nested selection";
    ingest::BuildOptions build;
    build.jobs = flags.jobs;
    build.progress = false;
    Progress progress("eval", 1);
    auto builder =
        [&](const synth::DatabaseRequest& r) -> absl::StatusOr<std::shared_ptr<const Database>> {
      progress.Message("database " + r.Label());
      ingest::BuildOptions b = build;
      b.exclude_takes = r.exclude_takes;
      b.exclude_classes = r.exclude_classes;
      ingest::BuildReport report;
      FS_ASSIGN_OR_RETURN(DatabaseContents contents, ingest::BuildContents(manifest, b, &report));
      return Database::FromContents(std::move(contents), manifest.name + " " + r.Label());
    };
    FS_ASSIGN_OR_RETURN(std::vector<synth::FoldResult> folds_done,
                        synth::RunProtocol(ptakes, folds, methods, protocol, builder,
                                           [&](long done, long total, const std::string& what) {
                                             progress.SetTotal(total);
                                             progress.Update(done, what);
                                           }));
    progress.Finish();
    protocol_json = synth::ProtocolJson(ptakes, folds_done);
    for (synth::FoldResult& fr : folds_done) {
      for (synth::TakeEvaluation& ev : fr.evaluations) results.push_back(std::move(ev));
    }
  } else {
    mode = "database " + flags.synth.db;
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, Database::Open(flags.synth.db));
    Progress progress("eval", static_cast<long>(flags.takes.size()) * 100);
    for (size_t i = 0; i < flags.takes.size(); ++i) {
      FS_ASSIGN_OR_RETURN(Take t, LoadTake(flags.takes[i], load));
      for (const DbTake& dt : db->contents().takes) {
        if (dt.name == t.name) {
          progress.Message(
              absl::StrCat("warning: take ", t.name,
                           " is in the database: this measures recall, not synthesis"));
        }
      }
      const long base = static_cast<long>(i) * 100;
      FS_ASSIGN_OR_RETURN(
          synth::TakeEvaluation ev,
          synth::EvaluateTake(db, t, methods, metrics, [&](const std::string& method, double f) {
            progress.Update(base + static_cast<long>(f * 100), t.name + ": " + method);
          }));
      results.push_back(std::move(ev));
    }
    progress.Finish();
  }
  return WriteOutputs(flags, mode, results, protocol_json, Seconds(t_start));
}

}  // namespace

void RegisterEvalCommands(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "eval",
      "Evaluate synthesis against captured fingers, with the baselines (DESIGN.md protocol)");
  static EvalFlags flags;
  cmd->add_option("--manifest", flags.manifest, "Database manifest (builds the databases itself)");
  cmd->add_flag("--leave-one-out", flags.leave_one_out,
                "With --manifest: each take against a database of all the others");
  cmd->add_option("--split", flags.split,
                  "With --manifest: evaluate this split's takes against a database of the rest");
  cmd->add_option("--db", flags.synth.db, "A fixed database (with --takes)");
  cmd->add_option("--takes", flags.takes, "Take JSON files to evaluate against --db");
  cmd->add_option("--out", flags.out, "Output folder")->required();
  cmd->add_option("--jobs", flags.jobs, "Database build threads (0 = all)")->capture_default_str();
  cmd->add_option("--contact-mm", flags.contact_mm, "Fingertip contact distance (mm)")
      ->capture_default_str();
  cmd->add_option("--methods", flags.methods,
                  "Methods to run (default: the evaluation's; --method is then ignored): " +
                      synth::MethodNames())
      ->delimiter(',');
  cmd->add_flag(
      "--unseen-class", flags.unseen_class,
      "With --manifest: each fold also removes its test takes' collider classes from the "
      "database's catalog (and every take using them): the query-time path of a new object");
  cmd->add_option(
      "--select", flags.select,
      "Nested selection of a synthesis option: NAME=v1,v2,… (a row of the option table, "
      "engine units; repeatable: the grid is the product), chosen per fold and method on "
      "the inner leave-one-out of the fold's training takes");
  cmd->add_option("--max-grid", flags.max_grid, "Largest --select grid allowed")
      ->capture_default_str()
      ->check(CLI::Range(1, 4096));
  AddSynthesisOptions(cmd, &flags.synth);
  cmd->callback([&]() {
    absl::Status s;
    const int modes = !flags.manifest.empty() + !flags.synth.db.empty();
    if (modes != 1) {
      s = UsageError(
          "eval: give either --manifest (with --leave-one-out or --split) or --db with --takes");
    } else if (!flags.manifest.empty() && flags.leave_one_out == !flags.split.empty()) {
      s = UsageError("eval --manifest: give exactly one of --leave-one-out and --split");
    } else if (!flags.synth.db.empty() && (flags.unseen_class || !flags.select.empty())) {
      s = UsageError(
          "eval --db: --unseen-class and --select need --manifest (they build their databases)");
    } else if (!flags.synth.db.empty() && flags.takes.empty()) {
      s = UsageError("eval --db: give the takes to evaluate with --takes");
    } else {
      s = RunEval(flags);
    }
    std::exit(s.ok() ? 0 : Fail(s));
  });
}

}  // namespace fingersynth::cli
