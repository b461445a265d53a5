// Joining the partial databases of a sharded build (`fingersynth-ingest build --shard I/N`, then
// `fingersynth-ingest merge`): the shards' takes are interleaved back into manifest order, every
// table is re-based (take, segment, frame and variant row numbers), and only the per-partition
// projection and kNN index are rebuilt. The tables equal those of a single build of the same takes
// bit for bit (the kNN blob too when the backend's build is deterministic: exact, exact_kdtree,
// hnsw; FLANN's is not), because each take's rows are computed by the same code whichever process
// builds it and the single build also assembles takes in manifest order.
//
// The parts must be the N shards of one build: the same manifest (hash), build parameters, hand
// model, features, kNN parameters, class catalog and exclusions, each shard index 0 … N−1 exactly
// once; every --exclude must have been found by some shard, take names must be unique across
// shards, and each side's hand layout (joints, chain lengths, contact sensors) must agree. Any
// violation is InvalidArgument naming the part.
#pragma once

#include <string>
#include <vector>

#include "index/database.h"

namespace fingersynth::ingest {

struct MergePart {
  const DatabaseContents* contents = nullptr;
  std::string name;  // for messages (the file)
};

// The merged contents, partitions built (ready for WriteDatabase).
absl::StatusOr<DatabaseContents> MergeShards(const std::vector<MergePart>& parts,
                                             const std::string& generator);

}  // namespace fingersynth::ingest
