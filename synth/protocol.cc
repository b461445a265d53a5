#include "synth/protocol.h"

#include <algorithm>
#include <atomic>
#include <limits>
#include <mutex>
#include <set>
#include <thread>
#include <unordered_set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "core/hash.h"
#include "synth/option_table.h"

namespace fingersynth::synth {
namespace {

void SortUnique(std::vector<std::string>* v) {
  std::sort(v->begin(), v->end());
  v->erase(std::unique(v->begin(), v->end()), v->end());
}

bool SharesClass(const ProtocolTake& a, const std::vector<std::string>& classes) {
  for (const std::string& c : a.classes) {
    if (std::binary_search(classes.begin(), classes.end(), c)) return true;
  }
  return false;
}

// The request that leaves out `test` (and, unseen, their classes and every take using one).
DatabaseRequest Exclude(const std::vector<ProtocolTake>& takes, const std::vector<int>& test,
                        bool unseen_class, DatabaseRequest base = {}) {
  for (int i : test) {
    base.exclude_takes.push_back(takes[i].take->name);
    if (unseen_class) {
      for (const std::string& c : takes[i].classes) base.exclude_classes.push_back(c);
    }
  }
  SortUnique(&base.exclude_classes);
  if (unseen_class) {
    for (const ProtocolTake& t : takes) {
      if (SharesClass(t, base.exclude_classes)) base.exclude_takes.push_back(t.take->name);
    }
  }
  SortUnique(&base.exclude_takes);
  return base;
}

// FNV-1a of one frame's finger rotations of one hand, converted to float as ingest stores them.
uint64_t FrameRowHash(const float* row, int floats) {
  return Fnv1a(row, sizeof(float) * floats, kFnvOffsetBasis);
}

// The grid: every combination of the parameters' values, as {name: value} objects.
std::vector<nlohmann::json> Grid(const std::vector<SelectionParam>& select) {
  std::vector<nlohmann::json> grid = {nlohmann::json::object()};
  for (const SelectionParam& p : select) {
    std::vector<nlohmann::json> next;
    for (const nlohmann::json& g : grid) {
      for (const nlohmann::json& v : p.values) {
        nlohmann::json x = g;
        x[p.name] = v;
        next.push_back(std::move(x));
      }
    }
    grid = std::move(next);
  }
  return grid;
}

std::string GridLabel(const nlohmann::json& point) {
  std::vector<std::string> parts;
  for (const auto& [k, v] : point.items()) parts.push_back(k + "=" + v.dump());
  return absl::StrJoin(parts, ", ");
}

// Runs fn(i) for i in [0, n) on `jobs` threads; the first error is returned (others dropped).
absl::Status Parallel(size_t n, int jobs, const std::function<absl::Status(size_t)>& fn) {
  std::atomic<size_t> next{0};
  std::mutex mu;
  absl::Status first;
  auto worker = [&]() {
    for (;;) {
      const size_t i = next.fetch_add(1);
      if (i >= n) return;
      {
        std::lock_guard<std::mutex> lock(mu);
        if (!first.ok()) return;
      }
      absl::Status s = fn(i);
      if (!s.ok()) {
        std::lock_guard<std::mutex> lock(mu);
        if (first.ok()) first = std::move(s);
      }
    }
  };
  std::vector<std::thread> threads;
  for (int j = 1; j < std::max(1, jobs); ++j) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  return first;
}

// FailedPrecondition when the database holds the take by name or more than max_shared of its hand
// frames (a leaked take has all of them; a held-out one none, or the poses takes can share
// exactly: held and rest poses of synthetic capture, half of a demo gesture take's frames).
absl::Status CheckIsolation(const Database& db, const DatabaseRequest& request, const Take& t,
                            double max_shared, int* leaked) {
  for (const DbTake& dt : db.contents().takes) {
    if (dt.name == t.name) {
      return absl::FailedPreconditionError(
          absl::StrCat("the database ", request.Label(), " holds the take ", t.name));
    }
  }
  *leaked = LeakedFrames(db, t);
  const long frames = static_cast<long>(t.num_frames()) * t.hands.size();
  if (*leaked > max_shared * frames) {
    return absl::FailedPreconditionError(absl::StrCat("the database ", request.Label(), " holds ",
                                                      *leaked, " of the ", frames,
                                                      " hand frames of ", t.name));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<SelectionParam> ParseSelection(const std::string& text) {
  const size_t eq = text.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--select \"", text, "\": expected NAME=v1,v2,… (an option of the table)"));
  }
  SelectionParam p;
  p.name = text.substr(0, eq);
  const OptionSpec* spec = FindOption(p.name);
  if (spec == nullptr || p.name == "method") {
    std::string names;
    for (const OptionSpec& o : OptionTable()) {
      if (std::string(o.name) != "method")
        absl::StrAppend(&names, names.empty() ? "" : ", ", o.name);
    }
    return absl::InvalidArgumentError(absl::StrCat(
        "--select \"", text, "\": no selectable option \"", p.name, "\" (", names, ")"));
  }
  for (absl::string_view part : absl::StrSplit(text.substr(eq + 1), ',')) {
    const std::string v(part);
    nlohmann::json value = nlohmann::json::parse(v, nullptr, false);
    if (value.is_discarded() || value.is_object() || value.is_array()) value = v;  // a string
    SynthesisOptions probe;
    absl::Status s = OptionsFromJson({{p.name, value}}, &probe);
    if (s.ok()) s = ValidateOptionRanges(probe);
    if (!s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrCat("--select \"", text, "\": value \"", v, "\": ", s.message()));
    }
    p.values.push_back(std::move(value));
  }
  return p;
}

std::string DatabaseRequest::Label() const {
  std::string s = "without " + absl::StrJoin(exclude_takes, ", ");
  if (!exclude_classes.empty())
    absl::StrAppend(&s, " (classes ", absl::StrJoin(exclude_classes, ", "), ")");
  return s;
}

bool DatabaseRequest::operator<(const DatabaseRequest& o) const {
  return std::tie(exclude_takes, exclude_classes) < std::tie(o.exclude_takes, o.exclude_classes);
}

std::vector<ProtocolTake> ProtocolTakes(const std::vector<Take>& takes) {
  std::vector<ProtocolTake> out;
  for (const Take& t : takes) {
    ProtocolTake p{&t, {}};
    for (const Collider& c : t.colliders) p.classes.push_back(c.class_name);
    SortUnique(&p.classes);
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<Fold> LeaveOneOutFolds(const std::vector<ProtocolTake>& takes, bool unseen_class) {
  std::vector<Fold> folds;
  for (int i = 0; i < static_cast<int>(takes.size()); ++i) {
    folds.push_back({{i}, Exclude(takes, {i}, unseen_class)});
  }
  return folds;
}

Fold SplitFold(const std::vector<ProtocolTake>& takes, const std::vector<int>& test,
               bool unseen_class) {
  return {test, Exclude(takes, test, unseen_class)};
}

int LeakedFrames(const Database& db, const Take& test) {
  const DatabaseContents& c = db.contents();
  int leaked = 0;
  for (const TakeHand& th : test.hands) {
    const DbHand& dh = c.hands[th.side == Side::kLeft ? 0 : 1];
    if (!dh.present || dh.num_frames() == 0) continue;
    const std::vector<int> joints = th.resolved.FingerJoints();
    if (static_cast<int>(joints.size()) != dh.num_joints()) continue;  // another rig: no overlap
    const int floats = dh.num_joints() * 4;
    std::unordered_set<uint64_t> rows;
    rows.reserve(dh.num_frames());
    for (int f = 0; f < dh.num_frames(); ++f) {
      rows.insert(FrameRowHash(&dh.rotations[static_cast<size_t>(f) * floats], floats));
    }
    const Motion& m = test.motion_of(th);
    std::vector<float> row(floats);
    for (int t = 0; t < m.num_frames(); ++t) {
      for (size_t j = 0; j < joints.size(); ++j) {
        const Quat q = m.LocalRotation(t, joints[j]);
        row[4 * j] = static_cast<float>(q.w());
        row[4 * j + 1] = static_cast<float>(q.x());
        row[4 * j + 2] = static_cast<float>(q.y());
        row[4 * j + 3] = static_cast<float>(q.z());
      }
      leaked += rows.count(FrameRowHash(row.data(), floats)) > 0;
    }
  }
  return leaked;
}

namespace {

struct InnerFold {
  int take;  // the inner test take
  DatabaseRequest request;
};

// One protocol run: the folds, their inner folds and the database cache they share.
class ProtocolRun {
 public:
  ProtocolRun(const std::vector<ProtocolTake>& takes, const std::vector<Method>& methods,
              const ProtocolOptions& options, const DatabaseBuilder& build,
              const std::function<void(long, long, const std::string&)>& progress)
      : takes_(takes),
        methods_(methods),
        options_(options),
        build_(build),
        progress_(progress),
        grid_(Grid(options.select)) {}

  absl::StatusOr<std::vector<FoldResult>> Run(const std::vector<Fold>& folds);

 private:
  absl::Status PlanInnerFolds(const std::vector<Fold>& folds);
  absl::StatusOr<std::shared_ptr<const Database>> GetDatabase(const DatabaseRequest& r);
  // The methods with each one's grid point chosen on fold f's inner folds (recorded in fr).
  absl::StatusOr<std::vector<Method>> Select(size_t f, FoldResult* fr);
  absl::Status EvaluateTests(const Fold& fold, const std::vector<Method>& methods, FoldResult* fr);
  void DropDatabasesUnusedAfter(const std::vector<Fold>& folds, size_t f);
  absl::StatusOr<Method> WithPoint(const Method& m, const nlohmann::json& point) const;
  void Tick(const std::string& what);

  const std::vector<ProtocolTake>& takes_;
  const std::vector<Method>& methods_;
  const ProtocolOptions& options_;
  const DatabaseBuilder& build_;
  const std::function<void(long, long, const std::string&)>& progress_;
  const std::vector<nlohmann::json> grid_;
  std::map<DatabaseRequest, std::shared_ptr<const Database>> cache_;
  std::vector<std::vector<InnerFold>> inner_;  // per fold
  std::mutex progress_mu_;
  long done_ = 0, total_ = 0;
};

absl::StatusOr<std::shared_ptr<const Database>> ProtocolRun::GetDatabase(const DatabaseRequest& r) {
  auto it = cache_.find(r);
  if (it != cache_.end()) return it->second;
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, build_(r));
  cache_.emplace(r, db);
  return db;
}

absl::StatusOr<Method> ProtocolRun::WithPoint(const Method& m, const nlohmann::json& point) const {
  Method out = m;
  FS_RETURN_IF_ERROR(OptionsFromJson(point, &out.options));
  return out;
}

void ProtocolRun::Tick(const std::string& what) {
  std::lock_guard<std::mutex> lock(progress_mu_);
  ++done_;
  if (progress_) progress_(done_, total_, what);
}

// The inner folds of each outer fold: its training takes, each left out in turn.
absl::Status ProtocolRun::PlanInnerFolds(const std::vector<Fold>& folds) {
  inner_.assign(folds.size(), {});
  for (size_t f = 0; f < folds.size(); ++f) {
    total_ += static_cast<long>(folds[f].test.size());
    if (options_.select.empty()) continue;
    const std::string& tested = takes_[folds[f].test.front()].take->name;
    const std::vector<std::string>& out = folds[f].database.exclude_takes;
    for (int i = 0; i < static_cast<int>(takes_.size()); ++i) {
      if (std::binary_search(out.begin(), out.end(), takes_[i].take->name)) continue;
      inner_[f].push_back({i, Exclude(takes_, {i}, options_.unseen_class, folds[f].database)});
    }
    const size_t training = inner_[f].size();
    if (training < 2) {
      return absl::InvalidArgumentError(absl::StrCat("--select: the fold testing ", tested, " has ",
                                                     training,
                                                     " training takes; nested selection needs "
                                                     "at least 2"));
    }
    for (const InnerFold& in : inner_[f]) {
      if (in.request.exclude_takes.size() >= takes_.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--select: the fold testing ", tested, " has ", training,
            " training takes; its inner fold without ", takes_[in.take].take->name,
            " would have an empty database (nested selection needs at least 3 takes)"));
      }
    }
    total_ += static_cast<long>(training * grid_.size());
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<Method>> ProtocolRun::Select(size_t f, FoldResult* fr) {
  const std::vector<InnerFold>& inner = inner_[f];
  for (const InnerFold& in : inner) fr->inner_takes.push_back(takes_[in.take].take->name);
  // Inner evaluations: (inner fold, grid point) pairs, each running every method.
  std::vector<std::pair<int, int>> tasks;
  std::vector<std::shared_ptr<const Database>> dbs(inner.size());
  for (size_t k = 0; k < inner.size(); ++k) {
    FS_ASSIGN_OR_RETURN(dbs[k], GetDatabase(inner[k].request));
    int leaked = 0;
    FS_RETURN_IF_ERROR(CheckIsolation(*dbs[k], inner[k].request, *takes_[inner[k].take].take,
                                      options_.max_shared_frames, &leaked));
    for (int g = 0; g < static_cast<int>(grid_.size()); ++g)
      tasks.push_back({static_cast<int>(k), g});
  }
  // sum[g][m]: Σ frames × angle error over the inner folds; frames[g][m]: Σ frames.
  const size_t M = methods_.size();
  std::vector<std::vector<double>> sum(grid_.size(), std::vector<double>(M, 0)), frames = sum;
  std::mutex mu;
  FS_RETURN_IF_ERROR(Parallel(tasks.size(), options_.jobs, [&](size_t i) -> absl::Status {
    const auto [k, g] = tasks[i];
    std::vector<Method> ms;
    for (const Method& m : methods_) {
      FS_ASSIGN_OR_RETURN(Method x, WithPoint(m, grid_[g]));
      ms.push_back(std::move(x));
    }
    const Take& t = *takes_[inner[k].take].take;
    FS_ASSIGN_OR_RETURN(TakeEvaluation ev, EvaluateTake(dbs[k], t, ms, options_.metrics));
    {
      std::lock_guard<std::mutex> lock(mu);
      for (size_t m = 0; m < ev.methods.size(); ++m) {
        const MetricSummary& s = ev.methods[m].summary;
        sum[g][m] += s.angle_error_deg * s.frames;
        frames[g][m] += s.frames;
      }
    }
    Tick(absl::StrCat(t.name, " (inner) ", GridLabel(grid_[g])));
    return absl::OkStatus();
  }));
  std::vector<Method> chosen = methods_;
  for (size_t m = 0; m < M; ++m) {
    MethodSelection sel;
    sel.method = methods_[m].name;
    double best = std::numeric_limits<double>::infinity();
    for (size_t g = 0; g < grid_.size(); ++g) {
      const double score = frames[g][m] > 0 ? sum[g][m] / frames[g][m] : 0;
      sel.labels.push_back(GridLabel(grid_[g]));
      sel.inner_score.push_back(score);
      if (score < best) {  // ties keep the earlier point
        best = score;
        sel.chosen = static_cast<int>(g);
      }
    }
    sel.chosen_values = grid_[sel.chosen];
    FS_ASSIGN_OR_RETURN(chosen[m], WithPoint(methods_[m], sel.chosen_values));
    fr->selection.push_back(std::move(sel));
  }
  return chosen;
}

absl::Status ProtocolRun::EvaluateTests(const Fold& fold, const std::vector<Method>& methods,
                                        FoldResult* fr) {
  FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, GetDatabase(fold.database));
  for (const DbTake& dt : db->contents().takes) fr->database_takes.push_back(dt.name);
  for (const DbClass& dc : db->contents().classes) fr->database_classes.push_back(dc.name);
  fr->database_build_id = db->contents().build_id;
  for (int i : fold.test) {
    const Take& t = *takes_[i].take;
    int leaked = 0;
    FS_RETURN_IF_ERROR(CheckIsolation(*db, fold.database, t, options_.max_shared_frames, &leaked));
    fr->leaked_frames += leaked;
    FS_ASSIGN_OR_RETURN(TakeEvaluation ev, EvaluateTake(db, t, methods, options_.metrics));
    fr->evaluations.push_back(std::move(ev));
    Tick(t.name);
  }
  return absl::OkStatus();
}

// Keeps the cache bounded: a database no later fold (or its inner folds) asks for is dropped.
void ProtocolRun::DropDatabasesUnusedAfter(const std::vector<Fold>& folds, size_t f) {
  auto same = [](const DatabaseRequest& a, const DatabaseRequest& b) {
    return !(a < b) && !(b < a);
  };
  for (auto it = cache_.begin(); it != cache_.end();) {
    bool used = false;
    for (size_t g = f + 1; g < folds.size() && !used; ++g) {
      used = same(folds[g].database, it->first);
      for (const InnerFold& in : inner_[g]) used = used || same(in.request, it->first);
    }
    it = used ? std::next(it) : cache_.erase(it);
  }
}

absl::StatusOr<std::vector<FoldResult>> ProtocolRun::Run(const std::vector<Fold>& folds) {
  if (static_cast<int>(grid_.size()) > options_.max_grid) {
    return absl::InvalidArgumentError(absl::StrCat("--select: the grid has ", grid_.size(),
                                                   " points, more than --max-grid ",
                                                   options_.max_grid));
  }
  FS_RETURN_IF_ERROR(PlanInnerFolds(folds));
  std::vector<FoldResult> results(folds.size());
  for (size_t f = 0; f < folds.size(); ++f) {
    results[f].fold = folds[f];
    std::vector<Method> chosen = methods_;
    if (!options_.select.empty()) {
      FS_ASSIGN_OR_RETURN(chosen, Select(f, &results[f]));
    }
    FS_RETURN_IF_ERROR(EvaluateTests(folds[f], chosen, &results[f]));
    DropDatabasesUnusedAfter(folds, f);
  }
  return results;
}

}  // namespace

absl::StatusOr<std::vector<FoldResult>> RunProtocol(
    const std::vector<ProtocolTake>& takes, const std::vector<Fold>& folds,
    const std::vector<Method>& methods, const ProtocolOptions& options,
    const DatabaseBuilder& build,
    const std::function<void(long, long, const std::string&)>& progress) {
  ProtocolRun run(takes, methods, options, build, progress);
  return run.Run(folds);
}

nlohmann::json ProtocolJson(const std::vector<ProtocolTake>& takes,
                            const std::vector<FoldResult>& folds) {
  nlohmann::json out = nlohmann::json::array();
  for (const FoldResult& fr : folds) {
    nlohmann::json j;
    j["test_takes"] = nlohmann::json::array();
    for (int i : fr.fold.test) j["test_takes"].push_back(takes[i].take->name);
    j["excluded_takes"] = fr.fold.database.exclude_takes;
    j["excluded_classes"] = fr.fold.database.exclude_classes;
    j["database_takes"] = fr.database_takes;
    j["database_classes"] = fr.database_classes;
    j["database_build_id"] = fr.database_build_id;
    j["leaked_frames"] = fr.leaked_frames;
    if (!fr.selection.empty()) {
      j["inner_takes"] = fr.inner_takes;
      j["selection"] = nlohmann::json::array();
      for (const MethodSelection& s : fr.selection) {
        j["selection"].push_back({{"method", s.method},
                                  {"grid", s.labels},
                                  {"inner_angle_error_deg", s.inner_score},
                                  {"chosen", s.chosen_values}});
      }
    }
    out.push_back(std::move(j));
  }
  return out;
}

}  // namespace fingersynth::synth
