#include "synth/path_stage.h"

#include "core/status.h"
#include "synth/candidate_source.h"
#include "synth/motion_graph.h"

namespace fingersynth::synth {
namespace {

Path CheapestPath(const CandidateLayers& layers) {
  const int L = static_cast<int>(layers.layers.size());
  Path path;
  path.choice.assign(L, 0);
  path.transition_cost.assign(L, 0.0);
  for (int l = 0; l < L; ++l) {
    path.rank.push_back(layers.layers[l].cost);
    path.cost += layers.layers[l].cost[0];
  }
  return path;
}

absl::StatusOr<Path> MotionGraphPath(const HandContext& ctx, const CandidateLayers& layers) {
  const std::vector<CandidateLayer>& ls = layers.layers;
  const std::vector<DbSegment>& segments = ctx.database.contents().segments;
  const int L = static_cast<int>(ls.size());
  std::vector<std::vector<JoinState>> starts(L), ends(L);
  std::vector<std::vector<double>> unary(L);
  for (int l = 0; l < L; ++l) {
    unary[l] = ls[l].cost;
    for (int id : ls[l].ids) {
      const Source src{&ctx.db_hand, &segments[id], ls[l].variant_class};
      starts[l].push_back(EndState(src, ls[l].input.length(), ctx.dt, true));
      ends[l].push_back(EndState(src, ls[l].input.length(), ctx.dt, false));
    }
  }
  auto transition = [&](int l, int i, int j) {
    const bool consecutive = segments[ls[l - 1].ids[i]].next == ls[l].ids[j];
    return TransitionCost(ends[l - 1][i], starts[l][j], consecutive, ctx.options.transition);
  };
  FS_ASSIGN_OR_RETURN(GraphPath graph, ShortestPath(unary, transition));
  Path path;
  path.choice = graph.choice;
  path.cost = graph.cost;
  path.rank = ctx.options.average_by_path ? std::move(graph.through) : std::move(unary);
  path.transition_cost.assign(L, 0.0);
  for (int l = 1; l < L; ++l)
    path.transition_cost[l] = transition(l, path.choice[l - 1], path.choice[l]);
  return path;
}

}  // namespace

absl::StatusOr<Path> ChoosePath(const HandContext& ctx, const CandidateLayers& layers) {
  if (ctx.stages.path == PathChoice::kMotionGraph && layers.layers.size() > 1) {
    return MotionGraphPath(ctx, layers);
  }
  return CheapestPath(layers);
}

}  // namespace fingersynth::synth
