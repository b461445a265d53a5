// Joining partial databases into one: the shards of a sharded build (`fingersynth-ingest build
// --shard I/N`, then `fingersynth-ingest merge`), and databases of different manifests built with
// the same parameters (an existing database plus new takes: an incremental build). The parts'
// takes are put in order — builds in the order their first part is given, each build's takes in
// its manifest order (shards interleaved back) — every table is re-based (take, segment, frame and
// variant row numbers), and only the per-partition projection and kNN index are rebuilt. The
// tables equal those of a single build of the same takes in that order bit for bit (the kNN blob
// too when the backend's build is deterministic: exact, exact_kdtree, hnsw; FLANN's is not),
// because each take's rows are computed by the same code whichever process builds it and the
// single build also assembles takes in manifest order.
//
// Every part must have the first's build parameters, hand model, features, kNN parameters, class
// catalog and class exclusions. Parts of one manifest are one build: either one whole database or
// its N shards, each shard index 0 … N−1 exactly once with the same exclusions, every --exclude
// found by some shard. Take names must be unique across all parts, and each side's hand layout
// (joints, chain lengths, contact sensors) must agree. Any violation is InvalidArgument naming the
// part. A merge of several manifests records them (hash, build ids, take counts) under
// "merged_from" in its build parameters, and its manifest text is the first manifest with every
// build's take entries (as their manifests name them).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "index/database.h"

namespace fingersynth::ingest {

struct MergePart {
  const DatabaseContents* contents = nullptr;
  std::string name;  // for messages (the file)
  // Where the part's bulk rows are when `contents` holds its tables only (ReadDatabaseTables);
  // null: in `contents`.
  const DatabaseRowReader* rows = nullptr;
};

// Called after each take is appended to the merged contents (MergeDatabaseFiles streams it).
using TakeSink = std::function<absl::Status(DatabaseContents*)>;

// The merged contents, partitions built (ready for WriteDatabase; with `after_take`, what the sink
// left in memory, for DatabaseStreamWriter::Finish).
absl::StatusOr<DatabaseContents> MergeShards(const std::vector<MergePart>& parts,
                                             const std::string& generator,
                                             const TakeSink& after_take = {});

struct MergeReport {
  int takes = 0, segments = 0, parts = 0;
};

// `fingersynth-ingest merge`: the files' tables read (ReadDatabaseTables), their rows streamed take
// by take into `out` (DatabaseStreamWriter inside CommitFileAtomically): memory is the parts'
// tables and the merged one's (some 6 % of each file), not the files.
absl::Status MergeDatabaseFiles(const std::vector<std::string>& inputs, const std::string& out,
                                const std::string& generator, MergeReport* report = nullptr);

}  // namespace fingersynth::ingest
