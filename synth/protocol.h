// The evaluation protocol of `fingersynth eval` as folds over a set of takes, built to resist
// selection (issue 14):
//
// - Folds. Leave-one-take-out: each take is tested against a database of the others. A split: the
//   split's takes against a database of the rest. With `unseen_class`, a fold also removes its
//   test takes' collider classes from the database's catalog (their colliders then take the
//   query-time path, as a new object does) and leaves out every other take that uses one of those
//   classes (the database has then never seen the object).
// - Nested selection. Each SelectionParam lists values of one synthesis option (a row of
//   synth/option_table.h, engine units); the grid is their product. For each fold and method, the
//   grid point is chosen on an inner leave-one-take-out over the fold's training takes only
//   (pooled angle error, ties to the earlier point), and the fold's test takes are then
//   synthesized with it: the figure reported never saw its own test set. Each method is selected
//   on its own, so baselines are tuned as honestly as the full method.
// - Isolation. Every database a fold evaluates against is checked: no take of that name, and not
//   more than max_shared_frames of a test take's captured frames (their finger rotations, as
//   stored) among the database's frames; the count found is reported (a leaked take has all of
//   them, a held-out real take none; synthetic takes share held and rest poses exactly, up to half
//   of a demo gesture take's frames).
//
// Databases come from a caller's builder (ingest, in the CLI) and are cached by what they exclude.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "synth/evaluate.h"

namespace fingersynth::synth {

struct SelectionParam {
  std::string name;                    // an option table row
  std::vector<nlohmann::json> values;  // in the row's engine unit and type
};
// "name=v1,v2,…" (numbers, true/false, or strings for string options); InvalidArgument naming
// the text for an unknown option, no values or a value of the wrong type or out of range.
absl::StatusOr<SelectionParam> ParseSelection(const std::string& text);

struct ProtocolOptions {
  bool unseen_class = false;
  std::vector<SelectionParam> select;  // empty: no selection, the methods' options as given
  int max_grid = 64;                   // limit on the grid's size (product of the value counts)
  int jobs = 1;                        // inner evaluations run in parallel on this many threads
  // A fold's database may hold at most this fraction of a test take's hand frames exactly (see
  // Isolation above); in [0, 1).
  double max_shared_frames = 0.9;
  MetricOptions metrics;
};

// What a database leaves out (sorted, so equal requests are equal keys).
struct DatabaseRequest {
  std::vector<std::string> exclude_takes;
  std::vector<std::string> exclude_classes;
  std::string Label() const;  // "without a, b (classes x)"
  bool operator<(const DatabaseRequest& o) const;
};
using DatabaseBuilder =
    std::function<absl::StatusOr<std::shared_ptr<const Database>>(const DatabaseRequest&)>;

// The takes of a protocol: loaded, with their collider classes.
struct ProtocolTake {
  const Take* take;
  std::vector<std::string> classes;  // sorted, unique
};
std::vector<ProtocolTake> ProtocolTakes(const std::vector<Take>& takes);

struct Fold {
  std::vector<int> test;  // indices into the protocol's takes
  DatabaseRequest database;
};
// One fold per take.
std::vector<Fold> LeaveOneOutFolds(const std::vector<ProtocolTake>& takes, bool unseen_class);
// One fold testing `test` (indices) against the rest.
Fold SplitFold(const std::vector<ProtocolTake>& takes, const std::vector<int>& test,
               bool unseen_class);

// Test-take hand frames whose captured finger rotations (float, as the database stores them) occur
// among the database's frames of the same hand side; a fold that saw its test take has them all.
int LeakedFrames(const Database& db, const Take& test);

struct MethodSelection {
  std::string method;
  std::vector<std::string> labels;  // grid points, "name=value, …"
  std::vector<double> inner_score;  // pooled inner angle error (°) per point
  int chosen = 0;
  nlohmann::json chosen_values;  // {name: value}
};

struct FoldResult {
  Fold fold;
  std::vector<std::string> database_takes, database_classes;
  std::string database_build_id;
  int leaked_frames = 0;
  std::vector<std::string> inner_takes;     // the takes the selection was made on
  std::vector<MethodSelection> selection;   // one per method (empty without select)
  std::vector<TakeEvaluation> evaluations;  // one per test take, the methods in order
};

// Runs every fold: the selection (if any), then the test takes with each method's chosen options.
// `progress(done, total, what)` after each evaluation. FailedPrecondition when a database holds a
// test take (by name, or more than max_shared_frames of its frames); InvalidArgument when the
// selection has too few takes for its inner folds or the grid is larger than max_grid.
absl::StatusOr<std::vector<FoldResult>> RunProtocol(
    const std::vector<ProtocolTake>& takes, const std::vector<Fold>& folds,
    const std::vector<Method>& methods, const ProtocolOptions& options,
    const DatabaseBuilder& build,
    const std::function<void(long, long, const std::string&)>& progress = {});

// The fold results as JSON (folds, databases, selections) for results.json.
nlohmann::json ProtocolJson(const std::vector<ProtocolTake>& takes,
                            const std::vector<FoldResult>& folds);

}  // namespace fingersynth::synth
