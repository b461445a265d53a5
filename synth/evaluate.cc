#include "synth/evaluate.h"

#include <nlohmann/json.hpp>

#include "core/hash.h"

namespace fingersynth::synth {

std::string MotionsHash(const std::vector<Motion>& motions) {
  uint64_t h = kFnvOffsetBasis;
  for (const Motion& m : motions) {
    const Motion::ChannelMatrix& ch = m.channels();
    const int64_t dims[2] = {ch.rows(), ch.cols()};
    h = Fnv1a(dims, sizeof dims, h);
    for (int64_t t = 0; t < ch.rows(); ++t) {
      for (int64_t c = 0; c < ch.cols(); ++c) {
        const double v = ch(t, c);
        h = Fnv1a(&v, sizeof v, h);
      }
    }
  }
  return HexHash(h);
}

std::string ReportHash(const std::string& report_json) {
  if (report_json.empty()) return "";
  nlohmann::json j = nlohmann::json::parse(report_json);
  j.erase("seconds");
  j.erase("realtime_factor");
  j.erase("database");  // a path or a name, not output
  j.erase("build_id");  // differs between builds of the same contents
  j.erase("source");    // the take file's path (where the checkout is)
  j.erase("method");    // inputs echoed, not output
  j.erase("options");
  j.erase("model");  // the hand model and counting options, inputs too
  const std::string text = j.dump();
  return HexHash(Fnv1a(text.data(), text.size()));
}

std::vector<Method> StandardMethods(const SynthesisOptions& options) {
  std::vector<Method> m;
  for (const MethodSpec& spec : Methods()) {
    if (!spec.in_evaluation) continue;
    m.push_back({spec.name, options});
    m.back().options.method = spec.name;
  }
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
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Synthesizer> engine,
                        Synthesizer::Create(db, options));
    absl::StatusOr<SynthesisResult> result = engine->Run(take);
    if (!result.ok()) return WithContext(result.status(), method.name);
    MethodResult mr;
    mr.method = method.name;
    mr.times = result->times;
    // A method without retrieval (the mean pose) has no segments to report.
    if (engine->method().stages.retrieval == RetrievalChoice::kDatabase) {
      mr.report_json = result->ReportJson(take, *db);
    }
    mr.output_hash = MotionsHash(result->motions);
    mr.report_hash = ReportHash(mr.report_json);
    MetricOptions mo = metrics;
    mo.counting = *engine->options().correction;
    for (size_t h = 0; h < take.hands.size(); ++h) {
      const TakeHand& th = take.hands[h];
      FS_ASSIGN_OR_RETURN(HandModel model,
                          HandModel::Build(take.motion_of(th).skeleton(), th.resolved,
                                           *engine->options().hand_model));
      FS_ASSIGN_OR_RETURN(HandMetrics hm, CompareHand(take, static_cast<int>(h), model,
                                                      result->motions[th.motion], mo));
      mr.hands.push_back(std::move(hm));
      mr.sides.push_back(th.side);
    }
    std::vector<const HandMetrics*> ptrs;
    for (const HandMetrics& hm : mr.hands) ptrs.push_back(&hm);
    mr.summary = Summarize(ptrs, mo);
    if (method.name == "full") {
      for (size_t m = 0; m < take.motions.size(); ++m) {
        bool has_hand = false;
        for (const TakeHand& th : take.hands)
          has_hand = has_hand || th.motion == static_cast<int>(m);
        if (has_hand) mr.outputs.emplace_back(take.motions[m].id, std::move(result->motions[m]));
      }
    }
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
