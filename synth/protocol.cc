#include "synth/protocol.h"

#include <algorithm>
#include <atomic>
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

// FailedPrecondition when the database holds most of the take's frames (a leak: a take held out
// has none, up to a few poses that two takes can share exactly, e.g. a synthetic rest pose).
absl::Status CheckIsolation(const Database& db, const DatabaseRequest& request, const Take& t,
                            int* leaked) {
  for (const DbTake& dt : db.contents().takes) {
    if (dt.name == t.name) {
      return absl::FailedPreconditionError(
          absl::StrCat("the database ", request.Label(), " holds the take ", t.name));
    }
  }
  *leaked = LeakedFrames(db, t);
  const long frames = static_cast<long>(t.num_frames()) * t.hands.size();
  if (2L * *leaked > frames) {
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

absl::StatusOr<std::vector<FoldResult>> RunProtocol(
    const std::vector<ProtocolTake>& takes, const std::vector<Fold>& folds,
    const std::vector<Method>& methods, const ProtocolOptions& options,
    const DatabaseBuilder& build,
    const std::function<void(long, long, const std::string&)>& progress) {
  const std::vector<nlohmann::json> grid = Grid(options.select);
  if (static_cast<int>(grid.size()) > options.max_grid) {
    return absl::InvalidArgumentError(absl::StrCat("--select: the grid has ", grid.size(),
                                                   " points, more than --max-grid ",
                                                   options.max_grid));
  }
  const bool selecting = !options.select.empty();
  // Every database first (cached by request), with the work they serve.
  std::map<DatabaseRequest, std::shared_ptr<const Database>> cache;
  auto database = [&](const DatabaseRequest& r) -> absl::StatusOr<std::shared_ptr<const Database>> {
    auto it = cache.find(r);
    if (it != cache.end()) return it->second;
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, build(r));
    cache.emplace(r, db);
    return db;
  };
  // The inner folds of each outer fold: its training takes, each left out in turn.
  struct Inner {
    int take;
    DatabaseRequest request;
  };
  std::vector<std::vector<Inner>> inner(folds.size());
  std::vector<FoldResult> results(folds.size());
  for (size_t f = 0; f < folds.size(); ++f) {
    results[f].fold = folds[f];
    if (!selecting) continue;
    for (int i = 0; i < static_cast<int>(takes.size()); ++i) {
      const std::vector<std::string>& out = folds[f].database.exclude_takes;
      if (std::binary_search(out.begin(), out.end(), takes[i].take->name)) continue;
      DatabaseRequest r = Exclude(takes, {i}, options.unseen_class, folds[f].database);
      inner[f].push_back({i, std::move(r)});
      results[f].inner_takes.push_back(takes[i].take->name);
    }
    const size_t training = inner[f].size();
    for (const Inner& in : inner[f]) {
      if (in.request.exclude_takes.size() >= takes.size()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "--select: the fold testing ", takes[folds[f].test.front()].take->name, " has ",
            training, " training takes; its inner fold without ", takes[in.take].take->name,
            " would have an empty database (nested selection needs at least 3 takes)"));
      }
    }
    if (training < 2) {
      return absl::InvalidArgumentError(
          absl::StrCat("--select: the fold testing ", takes[folds[f].test.front()].take->name,
                       " has ", training, " training takes; nested selection needs at least 2"));
    }
  }
  long total = 0, done = 0;
  for (size_t f = 0; f < folds.size(); ++f) {
    total +=
        static_cast<long>(inner[f].size() * grid.size()) + static_cast<long>(folds[f].test.size());
  }
  std::mutex progress_mu;
  auto tick = [&](const std::string& what) {
    std::lock_guard<std::mutex> lock(progress_mu);
    ++done;
    if (progress) progress(done, total, what);
  };
  auto with_point = [&](const Method& m, const nlohmann::json& point) -> absl::StatusOr<Method> {
    Method out = m;
    FS_RETURN_IF_ERROR(OptionsFromJson(point, &out.options));
    return out;
  };
  for (size_t f = 0; f < folds.size(); ++f) {
    FoldResult& fr = results[f];
    std::vector<Method> chosen = methods;
    if (selecting) {
      // Inner evaluations: (inner fold, grid point) pairs, each running every method.
      struct Task {
        int inner;
        int point;
      };
      std::vector<Task> tasks;
      std::vector<std::shared_ptr<const Database>> inner_db(inner[f].size());
      for (size_t k = 0; k < inner[f].size(); ++k) {
        FS_ASSIGN_OR_RETURN(inner_db[k], database(inner[f][k].request));
        int leaked = 0;
        FS_RETURN_IF_ERROR(CheckIsolation(*inner_db[k], inner[f][k].request,
                                          *takes[inner[f][k].take].take, &leaked));
        for (int g = 0; g < static_cast<int>(grid.size()); ++g)
          tasks.push_back({static_cast<int>(k), g});
      }
      // score[g][m]: Σ frames × angle error over the inner folds, and Σ frames.
      std::vector<std::vector<double>> sum(grid.size(), std::vector<double>(methods.size(), 0));
      std::vector<std::vector<double>> frames(grid.size(), std::vector<double>(methods.size(), 0));
      std::mutex mu;
      FS_RETURN_IF_ERROR(Parallel(tasks.size(), options.jobs, [&](size_t i) -> absl::Status {
        const Task& task = tasks[i];
        std::vector<Method> ms;
        for (const Method& m : methods) {
          FS_ASSIGN_OR_RETURN(Method x, with_point(m, grid[task.point]));
          ms.push_back(std::move(x));
        }
        const Take& t = *takes[inner[f][task.inner].take].take;
        FS_ASSIGN_OR_RETURN(TakeEvaluation ev,
                            EvaluateTake(inner_db[task.inner], t, ms, options.metrics));
        {
          std::lock_guard<std::mutex> lock(mu);
          for (size_t m = 0; m < ev.methods.size(); ++m) {
            const MetricSummary& s = ev.methods[m].summary;
            sum[task.point][m] += s.angle_error_deg * s.frames;
            frames[task.point][m] += s.frames;
          }
        }
        tick(absl::StrCat(t.name, " (inner) ", GridLabel(grid[task.point])));
        return absl::OkStatus();
      }));
      for (size_t m = 0; m < methods.size(); ++m) {
        MethodSelection sel;
        sel.method = methods[m].name;
        double best = std::numeric_limits<double>::infinity();
        for (size_t g = 0; g < grid.size(); ++g) {
          const double score = frames[g][m] > 0 ? sum[g][m] / frames[g][m] : 0;
          sel.labels.push_back(GridLabel(grid[g]));
          sel.inner_score.push_back(score);
          if (score < best) {
            best = score;
            sel.chosen = static_cast<int>(g);
          }
        }
        sel.chosen_values = grid[sel.chosen];
        FS_ASSIGN_OR_RETURN(chosen[m], with_point(methods[m], sel.chosen_values));
        fr.selection.push_back(std::move(sel));
      }
    }
    // The fold's test takes with the chosen options.
    FS_ASSIGN_OR_RETURN(std::shared_ptr<const Database> db, database(folds[f].database));
    for (const DbTake& dt : db->contents().takes) fr.database_takes.push_back(dt.name);
    for (const DbClass& dc : db->contents().classes) fr.database_classes.push_back(dc.name);
    fr.database_build_id = db->contents().build_id;
    for (int i : folds[f].test) {
      const Take& t = *takes[i].take;
      int leaked = 0;
      FS_RETURN_IF_ERROR(CheckIsolation(*db, folds[f].database, t, &leaked));
      fr.leaked_frames += leaked;
      FS_ASSIGN_OR_RETURN(TakeEvaluation ev, EvaluateTake(db, t, chosen, options.metrics));
      fr.evaluations.push_back(std::move(ev));
      tick(t.name);
    }
    // Inner databases of this fold are not needed by later folds unless shared; keep the cache
    // bounded by dropping the ones no later fold uses.
    for (auto it = cache.begin(); it != cache.end();) {
      bool used = false;
      for (size_t g = f + 1; g < folds.size() && !used; ++g) {
        used = !(folds[g].database < it->first) && !(it->first < folds[g].database);
        for (const Inner& in : inner[g]) {
          used = used || (!(in.request < it->first) && !(it->first < in.request));
        }
      }
      it = used ? std::next(it) : cache.erase(it);
    }
  }
  return results;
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
