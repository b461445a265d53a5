// The database build (steps 1–2 of the pipeline, ../shared/DESIGN.md): every take of a manifest is
// loaded, segmented per hand, its wrist trajectories are expressed in their segments' reference
// frames and turned into features, and every interaction segment's finger motion is corrected
// against the canonical mesh of every class of the catalog. Then each (hand, kind) partition gets
// its projection and kNN index, and the file is written atomically (index/database.h).
//
// Parallel over takes' hands (BuildOptions::jobs threads), streamed: at most
// BuildOptions::max_takes_in_flight takes are held at once, and the results are assembled in
// manifest order, so the segment tables, features and corrected variants
// are identical whatever the number of jobs. (So is the default kNN index, exact_kdtree; FLANN's
// backends are not reproducible: Debian's FLANN shuffles with std::random_device.)
//
// Every hand of every take must have the same finger chain lengths per side as the first take that
// has that side (the database stores one joint layout per side); a mismatch is an error naming the
// take.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "index/database.h"
#include "ingest/manifest.h"

namespace fingersynth::ingest {

struct BuildOptions {
  int jobs = 0;                            // worker threads; 0 = all hardware threads
  std::vector<std::string> exclude_takes;  // take names left out (leave-one-take-out evaluation)
  // Classes left out of the database's catalog (the unseen-class protocol: no variants for them,
  // so their colliders take the query-time path). A take kept in the database must not use one
  // (InvalidArgument naming both): leave such takes out too.
  std::vector<std::string> exclude_classes;
  // Shard `shard_index` of `shard_count` (fingersynth-ingest build --shard I/N): only the selected
  // takes at positions i with i % shard_count == shard_index (manifest order, before exclusions)
  // are built, into a partial database that `MergeShards` (ingest/merge.h) joins with the other
  // shards into the single build's tables. The shard, its take positions and the exclusions are
  // recorded under "shard" in the partial's build parameters. An --exclude that names no take of
  // this shard is not an error here (another shard may hold it); the merge checks that some shard
  // found it. shard_count 1 = the whole build.
  int shard_index = 0;
  int shard_count = 1;
  // Takes held at once (loaded, being processed, or waiting to be assembled in manifest order);
  // 0 = 2 × jobs. A build's memory is about this many takes plus the small tables (segments,
  // features, frame tables: some 5 % of the file), whatever the manifest's size: BuildDatabase
  // streams each assembled take's rows to the file (index/database.h, DatabaseStreamWriter).
  int max_takes_in_flight = 0;
  bool progress = true;  // progress display on a terminal (stderr)
  std::string generator = "fingersynth-ingest";
};

// Time per stage, summed over worker threads for the per-take stages (seconds).
struct StageTimes {
  double classes = 0;   // canonical meshes of the catalog: trees and distance grids (wall)
  double load = 0;      // reading BVH / meshes, building hand models
  double segment = 0;   // proximity, hysteresis, speed splitting
  double features = 0;  // reference frames, wrist trajectories, raw features
  double correct = 0;   // corrected variants for every class
  double index = 0;     // PCA + kNN index (wall)
  double write = 0;     // HDF5 write, reopen and verify, fsync, rename (wall)
};

struct TakeSummary {
  std::string name;
  int frames = 0;
  int segments = 0, interaction_segments = 0;
  int variant_frames = 0;  // interaction hand-frames (each corrected once per class)
  double seconds = 0;      // thread time of this take
};

struct BuildReport {
  std::vector<TakeSummary> takes;
  long hand_frames = 0;     // Σ over takes and hands of frames
  long variant_frames = 0;  // Σ interaction hand-frames
  int classes = 0;
  int segments = 0, interaction_segments = 0;
  StageTimes times;
  double wall_seconds = 0;
  int jobs = 1;
  // A readable summary (what the command prints at the end).
  std::string Summary() const;
};

// Provenance shared by builds and merges: the current UTC time (ISO 8601) and a build id unique
// per call (the time and manifest hash mixed with std::random_device).
std::string UtcNow();
std::string NewBuildId(const std::string& build_time, const std::string& manifest_hash);

// Builds the in-memory contents (everything but the file).
absl::StatusOr<DatabaseContents> BuildContents(const Manifest& manifest,
                                               const BuildOptions& options, BuildReport* report);

// BuildContents + WriteDatabase(out_path).
absl::Status BuildDatabase(const Manifest& manifest, const std::string& out_path,
                           const BuildOptions& options, BuildReport* report);

}  // namespace fingersynth::ingest
