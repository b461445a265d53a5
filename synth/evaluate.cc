#include "synth/evaluate.h"

namespace fingersynth::synth {

std::vector<Method> StandardMethods(const SynthesisOptions& full) {
  std::vector<Method> m;
  m.push_back({"full", false, full});
  Method no_correction{"no_correction", false, full};
  no_correction.options.final_correction = false;
  m.push_back(no_correction);
  Method no_graph{"no_graph", false, full};
  no_graph.options.use_motion_graph = false;
  m.push_back(no_graph);
  Method nearest{"nearest", false, full};
  nearest.options.use_motion_graph = false;
  nearest.options.average_candidates = 1;
  m.push_back(nearest);
  Method jhs{"jhs12", false, full};
  jhs.options.interaction_segmentation = false;
  jhs.options.cost.correction = 0;
  jhs.options.use_variants = false;
  jhs.options.final_correction = false;
  m.push_back(jhs);
  m.push_back({"mean_pose", true, full});
  return m;
}

absl::StatusOr<TakeEvaluation> EvaluateTake(
    std::shared_ptr<const Database> db, const Take& take, const std::vector<Method>& methods,
    const MetricOptions& metrics, const std::function<void(const std::string&, double)>& progress) {
  TakeEvaluation ev;
  ev.take = take.name;
  ev.frames = take.num_frames();
  ev.frame_time = take.frame_time();
  for (size_t i = 0; i < methods.size(); ++i) {
    const Method& method = methods[i];
    if (progress) progress(method.name, static_cast<double>(i) / methods.size());
    SynthesisOptions options = method.options;
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Synthesizer> engine, Synthesizer::Create(db, options));
    absl::StatusOr<SynthesisResult> result =
        method.mean_pose ? engine->HoldMeanPose(take) : engine->Run(take);
    if (!result.ok()) return WithContext(result.status(), method.name);
    MethodResult mr;
    mr.method = method.name;
    mr.times = result->times;
    if (!method.mean_pose) mr.report_json = result->ReportJson(take, *db);
    MetricOptions mo = metrics;
    mo.counting = *engine->options().correction;
    for (size_t h = 0; h < take.hands.size(); ++h) {
      const TakeHand& th = take.hands[h];
      FS_ASSIGN_OR_RETURN(HandModel model, HandModel::Build(take.motion_of(th).skeleton(),
                                                            th.resolved, *engine->options().hand_model));
      FS_ASSIGN_OR_RETURN(HandMetrics hm, CompareHand(take, static_cast<int>(h), model,
                                                      result->motions[th.motion], mo));
      mr.hands.push_back(std::move(hm));
      mr.sides.push_back(th.side);
    }
    std::vector<const HandMetrics*> ptrs;
    for (const HandMetrics& hm : mr.hands) ptrs.push_back(&hm);
    mr.summary = Summarize(ptrs, mo);
    ev.methods.push_back(std::move(mr));
  }
  if (progress) progress("done", 1.0);
  return ev;
}

std::vector<std::pair<std::string, MetricSummary>> PoolMethods(
    const std::vector<TakeEvaluation>& takes, const MetricOptions& metrics) {
  std::vector<std::pair<std::string, MetricSummary>> out;
  if (takes.empty()) return out;
  for (size_t i = 0; i < takes.front().methods.size(); ++i) {
    std::vector<const HandMetrics*> ptrs;
    for (const TakeEvaluation& t : takes) {
      if (i >= t.methods.size()) continue;
      for (const HandMetrics& h : t.methods[i].hands) ptrs.push_back(&h);
    }
    out.emplace_back(takes.front().methods[i].method, Summarize(ptrs, metrics));
  }
  return out;
}

}  // namespace fingersynth::synth
