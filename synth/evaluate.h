// The evaluation harness: the full method and the baselines of ../shared/DESIGN.md run on the same
// takes against the same database, scored with synth/metrics.h.
//
// The methods are synth/method.h's table (those marked in_evaluation, in its order): the full
// method, its ablations and the baselines of the protocol.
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
  SynthesisOptions options;  // options.method == name
};

// Every method of the evaluation, each with the given options.
std::vector<Method> StandardMethods(const SynthesisOptions& options);

struct MethodResult {
  std::string method;
  std::vector<HandMetrics> hands;  // per take hand
  std::vector<Side> sides;
  MetricSummary summary;
  SynthesisTimes times;
  std::string report_json;  // the synthesis report ("" for mean_pose)
  // Fingerprints of the output (FNV-1a 64, hex): every channel of every output motion (the bytes of
  // the doubles), and the report without its timings and the inputs it echoes (source, database,
  // build id, method, options). Equal fingerprints = bit-identical output;
  // tests/synth/golden_output_test.cc compares them with outputs recorded before engine changes.
  std::string output_hash;
  std::string report_hash;
  // The output motions that hold a hand, with their Take::motions ids: kept for the "full" method
  // only (`fingersynth eval` writes them as the take's synthesis output), empty otherwise.
  std::vector<std::pair<std::string, Motion>> outputs;
};

// The fingerprints above, of a synthesis result.
std::string MotionsHash(const std::vector<Motion>& motions);
std::string ReportHash(const std::string& report_json);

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
