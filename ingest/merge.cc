#include "ingest/merge.h"

#include <algorithm>
#include <ctime>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "core/hash.h"
#include "core/json_util.h"
#include "ingest/build.h"

namespace fingersynth::ingest {
namespace {

struct ShardInfo {
  int index = 0, count = 0, selected = 0;
  std::vector<int> positions;
  std::vector<std::string> exclude_takes, excluded_found, exclude_classes;
  std::string params_without_shard;  // the build parameters as a single build records them
};

absl::StatusOr<ShardInfo> ReadShard(const MergePart& part) {
  const std::string ctx = part.name + ": /build/params_json";
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(part.contents->build_params_json, ctx));
  if (!j.is_object() || !j.contains("shard")) {
    return absl::InvalidArgumentError(
        part.name + ": not a shard (built without --shard; a whole database needs no merge)");
  }
  ShardInfo s;
  try {
    const nlohmann::json& sh = j.at("shard");
    s.index = sh.at("index").get<int>();
    s.count = sh.at("count").get<int>();
    s.selected = sh.at("selected").get<int>();
    s.positions = sh.at("positions").get<std::vector<int>>();
    s.exclude_takes = sh.at("exclude_takes").get<std::vector<std::string>>();
    s.excluded_found = sh.at("excluded_found").get<std::vector<std::string>>();
    s.exclude_classes = sh.at("exclude_classes").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(ctx, ": shard: ", e.what()));
  }
  if (s.count < 2 || s.index < 0 || s.index >= s.count) {
    return absl::InvalidArgumentError(
        absl::StrCat(ctx, ": shard ", s.index, "/", s.count, " is not a shard of a split build"));
  }
  if (s.positions.size() != part.contents->takes.size()) {
    return absl::InvalidArgumentError(absl::StrCat(ctx, ": shard lists ", s.positions.size(),
                                                   " take positions for ",
                                                   part.contents->takes.size(), " takes"));
  }
  for (int p : s.positions) {
    if (p < 0 || p >= s.selected || p % s.count != s.index) {
      return absl::InvalidArgumentError(absl::StrCat(ctx, ": take position ", p,
                                                     " does not belong to shard ", s.index, "/",
                                                     s.count, " of ", s.selected, " takes"));
    }
  }
  j.erase("shard");
  s.params_without_shard = j.dump(2);  // as BuildParams::ToJson writes it
  return s;
}

std::string ClassesKey(const DatabaseContents& c) {
  std::string k;
  for (const DbClass& x : c.classes) {
    absl::StrAppend(&k, x.name, "|", x.mesh, "|", x.centre[0], ",", x.centre[1], ",", x.centre[2],
                    ";");
  }
  return k;
}

template <class T>
void AppendRows(const std::vector<T>& from, size_t row0, size_t rows, size_t width,
                std::vector<T>* to) {
  to->insert(to->end(), from.begin() + row0 * width, from.begin() + (row0 + rows) * width);
}

// Appends take `t` of `from` to `into` as take `take_index`, re-basing every row number. The
// single build's Append (ingest/build.cc) adds a take's left hand, then its right hand: the same
// order here.
absl::Status AppendTake(const DatabaseContents& from, int t, int take_index,
                        const std::string& part, DatabaseContents* into) {
  into->takes.push_back(from.takes[t]);
  const int raw_dim = from.features.raw_dim();
  for (int side = 0; side < 2; ++side) {
    const DbHand& fh = from.hands[side];
    if (!fh.present) continue;
    // The take's rows of this hand: contiguous (takes are appended whole).
    int r0 = -1, r1 = -1, take_rows = 0;
    for (int r = 0; r < fh.num_frames(); ++r) {
      if (fh.frame_take[r] != t) continue;
      if (r0 < 0) r0 = r;
      r1 = r + 1;
      ++take_rows;
    }
    if (r0 < 0) continue;  // this hand is not in the take
    std::vector<int> segs;
    for (int s = 0; s < from.num_segments(); ++s) {
      if (from.segments[s].take == t && from.segments[s].hand == side) segs.push_back(s);
    }
    // Ingest writes a take's rows and a (take, hand)'s segments as contiguous blocks; the
    // re-basing below relies on it.
    if (take_rows != r1 - r0 || segs.empty() ||
        segs.back() - segs.front() + 1 != static_cast<int>(segs.size())) {
      return absl::InvalidArgumentError(absl::StrCat(
          part, ": take \"", from.takes[t].name, "\": its rows or segments are not contiguous"));
    }
    DbHand& h = into->hands[side];
    if (!h.present) {
      h.present = true;
      h.side = fh.side;
      h.wrist = fh.wrist;
      h.joints = fh.joints;
      h.chain_lengths = fh.chain_lengths;
      h.rest_offsets = fh.rest_offsets;
      h.num_contact_sensors = fh.num_contact_sensors;
      h.variants.resize(into->classes.size());
    } else if (h.joints != fh.joints || h.chain_lengths != fh.chain_lengths ||
               h.wrist != fh.wrist || h.num_contact_sensors != fh.num_contact_sensors ||
               h.rest_offsets != fh.rest_offsets) {
      return absl::InvalidArgumentError(absl::StrCat(
          part, ": take \"", from.takes[t].name, "\": the ", side == 0 ? "left" : "right",
          " hand's layout differs from the other shards' (one layout per side)"));
    }
    const int new_row0 = h.num_frames();
    const int first_segment = into->num_segments();
    int variant_from = -1, variant_rows = 0;
    for (int s : segs) {
      const DbSegment& d = from.segments[s];
      if (!d.interaction()) continue;
      if (variant_from < 0) variant_from = d.variant_row;
      variant_rows += d.length();
    }
    const int new_variant0 = h.num_variant_rows;
    auto new_id = [&](int old) -> int32_t {
      return old < 0 ? -1 : first_segment + (old - segs.front());
    };
    for (int s : segs) {
      DbSegment d = from.segments[s];
      d.take = take_index;
      d.row_begin = d.row_begin - r0 + new_row0;
      if (d.variant_row >= 0) d.variant_row = d.variant_row - variant_from + new_variant0;
      d.previous = new_id(d.previous);
      d.next = new_id(d.next);
      into->segments.push_back(d);
      AppendRows(from.raw_features, static_cast<size_t>(s), 1, static_cast<size_t>(raw_dim),
                 &into->raw_features);
    }
    const size_t rows = static_cast<size_t>(r1 - r0), row0 = static_cast<size_t>(r0);
    const size_t joints4 = static_cast<size_t>(fh.num_joints()) * 4;
    for (int r = r0; r < r1; ++r) {
      h.frame_take.push_back(take_index);
      h.frame_index.push_back(fh.frame_index[r]);
      h.frame_segment.push_back(new_id(fh.frame_segment[r]));
    }
    AppendRows(fh.rotations, row0, rows, joints4, &h.rotations);
    AppendRows(fh.wrist_position, row0, rows, 3, &h.wrist_position);
    AppendRows(fh.wrist_rotation, row0, rows, 4, &h.wrist_rotation);
    if (!fh.tip_clearance.empty()) AppendRows(fh.tip_clearance, row0, rows, 5, &h.tip_clearance);
    if (!fh.contact_sensors.empty()) {
      AppendRows(fh.contact_sensors, row0, rows, static_cast<size_t>(fh.num_contact_sensors),
                 &h.contact_sensors);
    }
    if (variant_rows > 0) {
      const size_t v0 = static_cast<size_t>(variant_from), nv = static_cast<size_t>(variant_rows);
      for (size_t k = 0; k < into->classes.size(); ++k) {
        const DbVariant& fv = fh.variants[k];
        DbVariant& v = h.variants[k];
        AppendRows(fv.rotations, v0, nv, joints4, &v.rotations);
        AppendRows(fv.change, v0, nv, 1, &v.change);
        AppendRows(fv.depth_before, v0, nv, 1, &v.depth_before);
        AppendRows(fv.depth_after, v0, nv, 1, &v.depth_after);
      }
      h.num_variant_rows += variant_rows;
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<DatabaseContents> MergeShards(const std::vector<MergePart>& parts,
                                             const std::string& generator) {
  if (parts.size() < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("merge needs the shards of one build (at least 2), got ", parts.size()));
  }
  std::vector<ShardInfo> info;
  for (const MergePart& p : parts) {
    if (p.contents == nullptr) return absl::InvalidArgumentError(p.name + ": no contents");
    FS_ASSIGN_OR_RETURN(ShardInfo s, ReadShard(p));
    info.push_back(std::move(s));
  }
  const DatabaseContents& first = *parts[0].contents;
  const ShardInfo& f = info[0];
  std::set<int> seen;
  std::set<std::string> found(f.excluded_found.begin(), f.excluded_found.end());
  for (size_t i = 0; i < parts.size(); ++i) {
    const DatabaseContents& c = *parts[i].contents;
    const ShardInfo& s = info[i];
    auto differ = [&](const char* what) {
      return absl::InvalidArgumentError(absl::StrCat(parts[i].name, ": ", what, " differs from ",
                                                     parts[0].name,
                                                     "'s (not a shard of the same build)"));
    };
    if (s.count != f.count || s.selected != f.selected) return differ("the shard count");
    if (c.manifest_hash != first.manifest_hash) return differ("the manifest");
    if (s.params_without_shard != f.params_without_shard) return differ("the build parameters");
    if (c.hand_model_json != first.hand_model_json) return differ("the hand model");
    if (c.features.ToJson() != first.features.ToJson()) return differ("the feature spec");
    if (KnnParamsToJson(c.knn) != KnnParamsToJson(first.knn)) return differ("the kNN parameters");
    if (ClassesKey(c) != ClassesKey(first)) return differ("the class catalog");
    if (s.exclude_takes != f.exclude_takes || s.exclude_classes != f.exclude_classes)
      return differ("the exclusions");
    if (!seen.insert(s.index).second) {
      return absl::InvalidArgumentError(
          absl::StrCat(parts[i].name, ": shard ", s.index, "/", s.count, " given twice"));
    }
    found.insert(s.excluded_found.begin(), s.excluded_found.end());
  }
  if (static_cast<int>(seen.size()) != f.count) {
    std::string missing;
    for (int k = 0; k < f.count; ++k)
      if (!seen.count(k)) absl::StrAppend(&missing, missing.empty() ? "" : ", ", k);
    return absl::InvalidArgumentError(
        absl::StrCat("merge: shards ", missing, " of ", f.count, " are missing"));
  }
  for (const std::string& x : f.exclude_takes) {
    if (!found.count(x)) {
      return absl::InvalidArgumentError("--exclude: no shard has a take named \"" + x + "\"");
    }
  }
  // Every take, in manifest order.
  std::vector<std::tuple<int, size_t, int>> order;  // (position, part, take)
  std::set<std::string> names;
  for (size_t i = 0; i < parts.size(); ++i) {
    for (size_t t = 0; t < info[i].positions.size(); ++t) {
      order.emplace_back(info[i].positions[t], i, static_cast<int>(t));
      if (!names.insert(parts[i].contents->takes[t].name).second) {
        return absl::InvalidArgumentError(absl::StrCat(
            parts[i].name, ": take name \"", parts[i].contents->takes[t].name, "\" is used twice"));
      }
    }
  }
  std::sort(order.begin(), order.end());

  DatabaseContents m;
  m.generator = generator;
  m.build_time = UtcNow();
  m.manifest_json = first.manifest_json;
  m.manifest_hash = first.manifest_hash;
  m.build_params_json = f.params_without_shard;
  m.hand_model_json = first.hand_model_json;
  m.features = first.features;
  m.knn = first.knn;
  m.classes = first.classes;
  m.build_id = NewBuildId(m.build_time, m.manifest_hash);
  for (const auto& [position, part, t] : order) {
    (void)position;
    FS_RETURN_IF_ERROR(AppendTake(*parts[part].contents, t, static_cast<int>(m.takes.size()),
                                  parts[part].name, &m));
  }
  FS_RETURN_IF_ERROR(BuildPartitions(&m));
  FS_RETURN_IF_ERROR(WithContext(m.Validate(), "merge"));
  return m;
}

}  // namespace fingersynth::ingest
