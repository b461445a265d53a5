#include "ingest/merge.h"

#include <algorithm>
#include <ctime>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/json_util.h"
#include "ingest/build.h"

namespace fingersynth::ingest {
namespace {

struct ShardInfo {
  bool whole = false;  // a whole database (built without --shard)
  int index = 0, count = 0, selected = 0;
  std::vector<int> positions;
  std::vector<std::string> exclude_takes, excluded_found, exclude_classes;
  std::string params_without_shard;  // the build parameters as a single build records them
};

// A part's build: the shard it is, or (a whole database) shard 0 of 1 holding every take.
absl::StatusOr<ShardInfo> ReadShard(const MergePart& part) {
  const std::string ctx = part.name + ": /build/params_json";
  FS_ASSIGN_OR_RETURN(nlohmann::json j, ParseJson(part.contents->build_params_json, ctx));
  if (!j.is_object()) return absl::InvalidArgumentError(ctx + ": not an object");
  ShardInfo s;
  if (!j.contains("shard")) {
    s.whole = true;
    s.index = 0;
    s.count = 1;
    s.selected = static_cast<int>(part.contents->takes.size());
    for (int t = 0; t < s.selected; ++t) s.positions.push_back(t);
    j.erase("merged_from");
    s.params_without_shard = j.dump(2);
    return s;
  }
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
absl::Status AppendTake(const MergePart& source, int t, int take_index, DatabaseContents* into) {
  const DatabaseContents& from = *source.contents;
  const std::string& part = source.name;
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
    if (source.rows != nullptr) {  // the part's bulk rows are in its file
      FS_RETURN_IF_ERROR(source.rows->Append(side, r0, r1 - r0, variant_rows > 0 ? variant_from : 0,
                                             variant_rows, &h));
      h.num_variant_rows += variant_rows;
      continue;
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
                                             const std::string& generator,
                                             const TakeSink& after_take) {
  if (parts.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(
        "merge needs at least 2 parts (the shards of a build, or databases to join), got ",
        parts.size()));
  }
  std::vector<ShardInfo> info;
  for (const MergePart& p : parts) {
    if (p.contents == nullptr) return absl::InvalidArgumentError(p.name + ": no contents");
    FS_ASSIGN_OR_RETURN(ShardInfo s, ReadShard(p));
    info.push_back(std::move(s));
  }
  // Every part must be built with the first's parameters (they decide every table's values).
  const DatabaseContents& first = *parts[0].contents;
  const ShardInfo& f = info[0];
  for (size_t i = 1; i < parts.size(); ++i) {
    const DatabaseContents& c = *parts[i].contents;
    auto differ = [&](const char* what) {
      return absl::InvalidArgumentError(
          absl::StrCat(parts[i].name, ": ", what, " differs from ", parts[0].name,
                       "'s (parts must be built with the same parameters and catalog)"));
    };
    if (info[i].params_without_shard != f.params_without_shard) {
      return differ("the build parameters");
    }
    if (c.hand_model_json != first.hand_model_json) return differ("the hand model");
    if (c.features.ToJson() != first.features.ToJson()) return differ("the feature spec");
    if (KnnParamsToJson(c.knn) != KnnParamsToJson(first.knn)) return differ("the kNN parameters");
    if (ClassesKey(c) != ClassesKey(first)) return differ("the class catalog");
    if (info[i].exclude_classes != f.exclude_classes) return differ("the excluded classes");
  }
  // Group the parts into builds (one manifest each), in order of first appearance.
  struct Group {
    std::vector<size_t> parts;
  };
  std::vector<Group> groups;
  std::map<std::string, size_t> group_of;  // manifest hash → group
  for (size_t i = 0; i < parts.size(); ++i) {
    auto [it, added] = group_of.emplace(parts[i].contents->manifest_hash, groups.size());
    if (added) groups.emplace_back();
    groups[it->second].parts.push_back(i);
  }
  for (const Group& g : groups) {
    const size_t g0 = g.parts[0];
    const ShardInfo& gf = info[g0];
    std::set<int> seen;
    std::set<std::string> found;
    for (size_t i : g.parts) {
      const ShardInfo& s = info[i];
      if (s.whole != gf.whole) {
        const size_t w = s.whole ? i : g0, other = s.whole ? g0 : i;
        return absl::InvalidArgumentError(
            absl::StrCat(parts[w].name, ": not a shard, but ", parts[other].name,
                         " is a shard of the same manifest's build (merge its shards instead)"));
      }
      if (s.count != gf.count || s.selected != gf.selected) {
        return absl::InvalidArgumentError(
            absl::StrCat(parts[i].name, ": the shard count differs from ", parts[g0].name,
                         "'s (not a shard of the same build)"));
      }
      if (s.exclude_takes != gf.exclude_takes) {
        return absl::InvalidArgumentError(
            absl::StrCat(parts[i].name, ": the exclusions differ from ", parts[g0].name,
                         "'s (not a shard of the same build)"));
      }
      if (!seen.insert(s.index).second) {
        return absl::InvalidArgumentError(
            s.whole
                ? absl::StrCat(parts[i].name, ": the same database given twice")
                : absl::StrCat(parts[i].name, ": shard ", s.index, "/", s.count, " given twice"));
      }
      found.insert(s.excluded_found.begin(), s.excluded_found.end());
    }
    if (static_cast<int>(seen.size()) != gf.count) {
      std::string missing;
      for (int k = 0; k < gf.count; ++k)
        if (!seen.count(k)) absl::StrAppend(&missing, missing.empty() ? "" : ", ", k);
      return absl::InvalidArgumentError(absl::StrCat("merge: shards ", missing, " of ", gf.count,
                                                     " are missing (the build of ", parts[g0].name,
                                                     ")"));
    }
    for (const std::string& x : gf.exclude_takes) {
      if (!found.count(x)) {
        return absl::InvalidArgumentError("--exclude: no shard has a take named \"" + x + "\"");
      }
    }
  }
  // Every take: builds in order of first appearance, each in its manifest order.
  std::vector<std::tuple<size_t, int, size_t, int>> order;  // (group, position, part, take)
  std::set<std::string> names;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    for (size_t i : groups[gi].parts) {
      for (size_t t = 0; t < info[i].positions.size(); ++t) {
        order.emplace_back(gi, info[i].positions[t], i, static_cast<int>(t));
        if (!names.insert(parts[i].contents->takes[t].name).second) {
          return absl::InvalidArgumentError(absl::StrCat(parts[i].name, ": take name \"",
                                                         parts[i].contents->takes[t].name,
                                                         "\" is used twice"));
        }
      }
    }
  }
  std::sort(order.begin(), order.end());

  DatabaseContents m;
  m.generator = generator;
  m.build_time = UtcNow();
  m.build_params_json = f.params_without_shard;
  m.hand_model_json = first.hand_model_json;
  m.features = first.features;
  m.knn = first.knn;
  m.classes = first.classes;
  if (groups.size() == 1) {
    m.manifest_json = first.manifest_json;
  } else {
    // Databases of several manifests (an existing database plus new takes): the first manifest
    // with every build's takes, in the merged order (their files as their manifests name them),
    // and the builds joined under "merged_from" in the build parameters.
    FS_ASSIGN_OR_RETURN(nlohmann::json joined,
                        ParseJson(first.manifest_json, parts[0].name + ": /build/manifest_json"));
    nlohmann::json takes = nlohmann::json::array();
    nlohmann::json from = nlohmann::json::array();
    for (const Group& g : groups) {
      const DatabaseContents& c = *parts[g.parts[0]].contents;
      FS_ASSIGN_OR_RETURN(
          nlohmann::json mj,
          ParseJson(c.manifest_json, parts[g.parts[0]].name + ": /build/manifest_json"));
      int count = 0;
      for (size_t i : g.parts) count += static_cast<int>(parts[i].contents->takes.size());
      if (mj.is_object() && mj.contains("takes") && mj["takes"].is_array()) {
        for (const auto& t : mj["takes"]) takes.push_back(t);
      }
      std::vector<std::string> ids;
      for (size_t i : g.parts) ids.push_back(parts[i].contents->build_id);
      from.push_back({{"manifest_hash", c.manifest_hash}, {"build_ids", ids}, {"takes", count}});
    }
    if (!joined.is_object()) {
      return absl::InvalidArgumentError(parts[0].name + ": /build/manifest_json: not an object");
    }
    joined["takes"] = takes;
    m.manifest_json = joined.dump(2);
    nlohmann::json params = nlohmann::json::parse(m.build_params_json);
    params["merged_from"] = from;
    m.build_params_json = params.dump(2);
  }
  m.manifest_hash = HexHash(Fnv1a(m.manifest_json.data(), m.manifest_json.size()));
  m.build_id = NewBuildId(m.build_time, m.manifest_hash);
  for (const auto& [group, position, part, t] : order) {
    (void)group;
    (void)position;
    FS_RETURN_IF_ERROR(AppendTake(parts[part], t, static_cast<int>(m.takes.size()), &m));
    if (after_take) FS_RETURN_IF_ERROR(after_take(&m));
  }
  FS_RETURN_IF_ERROR(BuildPartitions(&m));
  // A streamed merge is validated by its writer (DatabaseStreamWriter::Finish).
  if (!after_take) FS_RETURN_IF_ERROR(WithContext(m.Validate(), "merge"));
  return m;
}

absl::Status MergeDatabaseFiles(const std::vector<std::string>& inputs, const std::string& out,
                                const std::string& generator, MergeReport* report) {
  std::vector<DatabaseContents> tables(inputs.size());
  std::vector<std::unique_ptr<DatabaseRowReader>> readers;
  std::vector<MergePart> parts;
  for (size_t i = 0; i < inputs.size(); ++i) {
    FS_ASSIGN_OR_RETURN(tables[i], ReadDatabaseTables(inputs[i]));
    FS_ASSIGN_OR_RETURN(auto reader, DatabaseRowReader::Open(inputs[i], tables[i]));
    readers.push_back(std::move(reader));
  }
  for (size_t i = 0; i < inputs.size(); ++i) {
    parts.push_back({&tables[i], inputs[i], readers[i].get()});
  }
  return CommitFileAtomically(out, [&](const std::string& tmp) -> absl::Status {
    FS_ASSIGN_OR_RETURN(auto writer, DatabaseStreamWriter::Create(tmp));
    FS_ASSIGN_OR_RETURN(
        DatabaseContents merged,
        MergeShards(parts, generator, [&](DatabaseContents* c) { return writer->Flush(c); }));
    FS_RETURN_IF_ERROR(writer->Finish(merged));
    if (report != nullptr) {
      report->takes = static_cast<int>(merged.takes.size());
      report->segments = merged.num_segments();
      report->parts = static_cast<int>(parts.size());
    }
    return absl::OkStatus();
  });
}

}  // namespace fingersynth::ingest
