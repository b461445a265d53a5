// The evaluation harness: the full method and the baselines of ../shared/DESIGN.md run on the same
// takes against the same database, scored with synth/metrics.h.
//
// Methods (StandardMethods):
// - "full":          the whole pipeline (SynthesisOptions as given);
// - "no_correction": the full method without step 7's collision correction (smoother kept);
// - "no_graph":      the full method without the motion graph (an ablation, not a DESIGN.md
//                    baseline): each input segment averages its cheapest candidates by segment cost;
// - "nearest":       the nearest single segment (DESIGN.md): each input segment takes its cheapest
//                    candidate alone — no transition costs, no graph, no averaging — then the same
//                    blending and final correction as the full method;
// - "jhs12":         Jörg, Hodgins & Safonova 2012 without interaction terms: input segmented by
//                    wrist speed only, free-segment (heading-frame) candidates, w_c = 0, captured
//                    rotations, no collision correction;
// - "mean_pose":     the database's mean hand pose held still.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "synth/metrics.h"
#include "synth/synthesize.h"

namespace fingersynth::synth {

struct Method {
  std::string name;
  bool mean_pose = false;  // the static baseline (options unused)
  SynthesisOptions options;
};

std::vector<Method> StandardMethods(const SynthesisOptions& full);

struct MethodResult {
  std::string method;
  std::vector<HandMetrics> hands;  // per take hand
  std::vector<Side> sides;
  MetricSummary summary;
  SynthesisTimes times;
  std::string report_json;  // the synthesis report ("" for mean_pose)
};

struct TakeEvaluation {
  std::string take;
  int frames = 0;
  double frame_time = 0;
  std::vector<MethodResult> methods;  // StandardMethods order
};

// Runs every method on one take. `progress(method, fraction)` is called between methods.
absl::StatusOr<TakeEvaluation> EvaluateTake(
    std::shared_ptr<const Database> db, const Take& take, const std::vector<Method>& methods,
    const MetricOptions& metrics = {},
    const std::function<void(const std::string&, double)>& progress = {});

// Pools each method over several takes (in the order of the first take's methods).
std::vector<std::pair<std::string, MetricSummary>> PoolMethods(
    const std::vector<TakeEvaluation>& takes, const MetricOptions& metrics = {});

}  // namespace fingersynth::synth
