// The fingersynth database: one immutable, self-describing HDF5 file with the segmented capture,
// the corrected finger variants per collider class, the wrist-trajectory features and their kNN
// indices. The layout (every group, dataset and attribute) is documented in
// schemas/database_layout.md; tests/index/database_test.cc keeps that document and WriteDatabase()
// in agreement.
//
// Writing: ingest fills a DatabaseContents, calls BuildPartitions() (PCA + kNN index per partition)
// and WriteDatabase(), which writes a temporary file in the destination's folder, closes it,
// reopens and verifies it with Database::Open, fsyncs it, renames it over the destination and
// fsyncs the folder: a build killed at any moment leaves the previous file intact and no partial
// file under the final name.
//
// Reading: Database::Open reads everything into memory (the file is small next to RAM: rotations
// are float32) and verifies it: the format tag and major version, every dataset's dtype and shape
// (Fletcher32 and HDF5's metadata checksums catch flipped bytes), the consistency of the segment
// table with the per-frame arrays, finiteness, the feature hashes, and each kNN blob against its
// header before FLANN reads it. The Database is then immutable; every const method is safe from
// any number of threads.
//
// Partitions: one kNN index per (hand side, segment kind): left/right × free/interaction.
// Interaction segments of every class share an index, because every interaction segment carries a
// corrected variant for every class of the catalog (a mug grasp can serve a cup input through its
// cup variant); the collider class enters the segment cost through the variant's correction
// magnitude instead of restricting the candidates.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/graft.h"
#include "core/hand_map.h"
#include "core/status.h"
#include "index/features.h"
#include "index/knn_index.h"

namespace fingersynth {

inline constexpr char kDatabaseFormat[] = "fingersynth-db";
// Major: incompatible layout changes (readers reject a newer major). Minor: additions only.
inline constexpr int kDatabaseVersionMajor = 1;
inline constexpr int kDatabaseVersionMinor = 1;  // 1.1: tip_clearance, contact_sensors

// Tip clearances are stored clamped to ± this (metres): farther is "not near anything".
inline constexpr float kTipClearanceCap = 1.0f;

enum class SegmentKind : int32_t { kFree = 0, kInteraction = 1 };
const char* SegmentKindName(SegmentKind k);  // "free" / "interaction"

// One segment of one hand of one take.
struct DbSegment {
  int32_t hand = 0;         // 0 = left, 1 = right (DatabaseContents::hands index)
  int32_t take = 0;         // DatabaseContents::takes index
  int32_t frame_begin = 0;  // frames [frame_begin, frame_end) of the take
  int32_t frame_end = 0;
  int32_t row_begin = 0;  // first row of the hand's per-frame arrays; length() rows follow
  SegmentKind kind = SegmentKind::kFree;
  int32_t class_id = -1;     // DatabaseContents::classes index of its collider (-1 when free)
  int32_t variant_row = -1;  // first row of the hand's variant arrays (-1 when free)
  int32_t previous = -1;     // the segment before it in the same take and hand (-1 if first)
  int32_t next = -1;         // the segment after it (-1 if last)
  int length() const { return frame_end - frame_begin; }
  bool interaction() const { return kind == SegmentKind::kInteraction; }
};

// Corrected finger motion of the interaction frames of one hand against one class's canonical mesh.
struct DbVariant {
  std::vector<float> rotations;  // V × J × 4, corrected local rotations R* (w, x, y, z)
  std::vector<float> change;  // V, Σ_j ‖R*_j − R_j‖ (Frobenius norms of matrix differences)
  std::vector<float> depth_before;  // V, deepest capsule penetration before correction (m)
  std::vector<float> depth_after;   // V, after (m)
};

// Per-hand data. J = finger joints (the chains of the hand map, thumb … pinky, base → last).
struct DbHand {
  bool present = false;
  Side side = Side::kLeft;
  std::string wrist;                                // joint name
  std::vector<std::string> joints;                  // J finger joint names
  std::array<int, kNumFingers> chain_lengths = {};  // Σ = J
  std::vector<float> rest_offsets;                  // J × 3, rest offsets of the joints (m)
  // Per frame (F rows, all takes of this hand concatenated in take order).
  std::vector<int32_t> frame_take;     // F
  std::vector<int32_t> frame_index;    // F, the frame in its take
  std::vector<int32_t> frame_segment;  // F, the segment the frame belongs to
  std::vector<float> rotations;        // F × J × 4, captured local finger rotations (w, x, y, z)
  std::vector<float> wrist_position;   // F × 3, wrist in its segment's reference frame (m)
  std::vector<float> wrist_rotation;   // F × 4, wrist rotation in that frame (w, x, y, z)
  // F × 5 (thumb … pinky), the captured fingertips' clearance to the take's own colliders
  // (core/contact.h; metres, clamped to [−kTipClearanceCap, kTipClearanceCap]). Empty in files of
  // format 1.0, which have none (contact transfer is then off).
  std::vector<float> tip_clearance;
  // F × S: the captured hand's contact sensors (core/contact.h; the build parameters'
  // contact_sensors say which, S = their count), against the take's own colliders. Empty in 1.0.
  std::vector<float> contact_sensors;
  int num_contact_sensors = 0;      // S
  int num_variant_rows = 0;         // V
  std::vector<DbVariant> variants;  // one per class (DatabaseContents::classes order)

  int num_frames() const { return static_cast<int>(frame_take.size()); }
  int num_joints() const { return static_cast<int>(joints.size()); }
};

struct DbTake {
  std::string name;
  std::string source;  // the take file as named by the manifest
  int32_t frames = 0;
  double frame_time = 0;  // seconds
};

struct DbClass {
  std::string name;
  std::string mesh;                          // canonical mesh file as named by the manifest
  std::array<double, 3> centre = {0, 0, 0};  // its bounds centre in its own frame (m)
};

// One kNN partition: the segments of one hand and kind, their projected features and the index.
struct DbPartition {
  int32_t hand = 0;
  SegmentKind kind = SegmentKind::kFree;
  std::vector<int32_t> segments;  // n segment ids; index row i = segments[i]
  FeatureProjection projection;
  std::vector<float> features;  // n × projection.dim
  std::string knn_blob;         // KnnIndex::Serialize()
  std::shared_ptr<const KnnIndex> index;
  std::string name() const;  // e.g. "left_interaction"
};

// Rows of each hand's per-frame float arrays (rotations, wrist poses, tip clearance, contact
// sensors) and variant arrays that a DatabaseStreamWriter has already moved to the file. In a
// streamed DatabaseContents those arrays hold only the rows after these; the integer frame tables
// (frame_take, frame_index, frame_segment), num_variant_rows and everything else stay whole.
struct StreamedRows {
  std::array<int64_t, 2> frames = {0, 0};
  std::array<int64_t, 2> variant_rows = {0, 0};
};

struct DatabaseContents {
  // Provenance (root attributes).
  std::string build_id;           // unique per build
  std::string build_time;         // UTC, ISO 8601
  std::string generator;          // e.g. "fingersynth-ingest 0.1"
  std::string manifest_hash;      // FNV-1a 64 (hex) of the manifest text
  std::string manifest_json;      // the manifest text
  std::string build_params_json;  // effective build parameters (all defaults filled in)
  std::string hand_model_json;    // hand model options used for the corrections
  FeatureSpec features;
  KnnParams knn;

  std::vector<DbTake> takes;
  std::vector<DbClass> classes;
  std::array<DbHand, 2> hands;  // [left, right]
  std::vector<DbSegment> segments;
  std::vector<float> raw_features;  // S × features.raw_dim()
  std::vector<DbPartition> partitions;

  int num_segments() const { return static_cast<int>(segments.size()); }
  // Consistency of tables and arrays (what Open verifies after reading). With `streamed`, the
  // float arrays hold only the rows after the streamed ones (their values were checked when they
  // were streamed).
  absl::Status Validate(const StreamedRows* streamed = nullptr) const;
};

// kNN parameters as JSON (the root @index_params, a manifest's build.index) and back; strict,
// errors name `context` and the member.
std::string KnnParamsToJson(const KnnParams& params);
absl::StatusOr<KnnParams> KnnParamsFromJson(const nlohmann::json& j, const std::string& context);

// Fits each partition's projection and builds its kNN index from contents->raw_features.
absl::Status BuildPartitions(DatabaseContents* contents);

// Writes the file atomically and verifies it (see above): a DatabaseStreamWriter inside
// CommitFileAtomically.
absl::Status WriteDatabase(const DatabaseContents& contents, const std::string& path);

// Writes a database file whose bulk (the per-frame float arrays and the corrected variants, some
// 95 % of the bytes) is streamed: the caller appends takes to a DatabaseContents and calls Flush
// now and then, which moves those rows to the file and out of memory, so a build holds only the
// integer frame tables, segments and features of everything (about 5 % of the file) and the rows
// since the last Flush. The file is the same as WriteDatabase's (the same datasets, dims and
// values; those arrays are appendable datasets in both). Finish validates what is left in memory
// against the streamed counts (DatabaseContents::Validate), writes the rest, closes the file and
// verifies it: every dataset written is read back in slabs and its FNV-1a hash compared with the
// hash of what was written. It writes `path` in place: run it inside CommitFileAtomically (as
// WriteDatabase and the ingest build do) so a failure never replaces an existing file.
class DatabaseStreamWriter {
 public:
  static absl::StatusOr<std::unique_ptr<DatabaseStreamWriter>> Create(const std::string& path);
  ~DatabaseStreamWriter();
  DatabaseStreamWriter(const DatabaseStreamWriter&) = delete;
  DatabaseStreamWriter& operator=(const DatabaseStreamWriter&) = delete;

  // Appends the rows `c` holds in memory (checked finite) and clears them from `c`. A hand's
  // layout (joints, contact sensors, whether it has tip clearances) and the class catalog are
  // fixed by the first Flush that sees them; a later change is InvalidArgument.
  absl::Status Flush(DatabaseContents* c);
  // Everything else, then close and verify (see above). Once only.
  absl::Status Finish(const DatabaseContents& c);
  const StreamedRows& streamed() const;

 private:
  struct Impl;
  explicit DatabaseStreamWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// A database file's tables without its bulk rows: everything Database::Open reads but the hands'
// per-frame float arrays and variant arrays, whose shapes are checked and whose row counts go to
// *in_file (the contents validate as streamed with those counts). A merge reads its parts this way
// and their rows take by take (DatabaseRowReader), so it holds the tables, not the files.
absl::StatusOr<DatabaseContents> ReadDatabaseTables(const std::string& path,
                                                    StreamedRows* in_file = nullptr);

// Reads rows of a database file's bulk arrays (the ones ReadDatabaseTables leaves out).
class DatabaseRowReader {
 public:
  // `tables`: the file's ReadDatabaseTables result (for its class catalog).
  static absl::StatusOr<std::unique_ptr<DatabaseRowReader>> Open(const std::string& path,
                                                                 const DatabaseContents& tables);
  ~DatabaseRowReader();
  // Appends hand `side`'s per-frame rows [row0, row0 + rows) and variant rows
  // [variant0, variant0 + variant_rows) of every class to `into`'s arrays (checked finite).
  absl::Status Append(int side, int64_t row0, int64_t rows, int64_t variant0, int64_t variant_rows,
                      DbHand* into) const;

 private:
  struct Impl;
  explicit DatabaseRowReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

struct DatabaseSearchResult {
  std::vector<int64_t> segments;  // n × k segment ids (-1: fewer than k found)
  std::vector<float> sq_dists;    // n × k squared feature distances (+inf for missing)
};

class Database {
 public:
  static absl::StatusOr<std::shared_ptr<const Database>> Open(const std::string& path);
  // An in-memory database (leave-one-take-out evaluation builds one per take without writing it):
  // contents after BuildPartitions(), checked with Validate(). `name` stands in for the path.
  static absl::StatusOr<std::shared_ptr<const Database>> FromContents(DatabaseContents contents,
                                                                      const std::string& name);

  const DatabaseContents& contents() const { return contents_; }
  const std::string& path() const { return path_; }
  const FeatureSpec& feature_spec() const { return contents_.features; }
  int raw_dim() const { return contents_.features.raw_dim(); }
  // The partition of a hand and kind, or -1 when the database has none (no such segments).
  int FindPartition(Side side, SegmentKind kind) const;
  // Row-major n × raw_dim() raw features (RawFeature()) of n queries → k nearest segments of the
  // partition each (FAISS-like: sorted by distance, ties by id; -1 / +inf padding when the
  // partition has fewer than k). InvalidArgument for a bad partition, dim != raw_dim(), k ≤ 0,
  // n < 0, k or n above the limits, or non-finite query values (naming the row and column).
  absl::Status Search(int partition, const float* raw_queries, int n, int dim, int k,
                      DatabaseSearchResult* out) const;
  static constexpr int kMaxQueries = 1 << 20;
  static constexpr int kMaxK = 4096;

 private:
  Database() = default;
  std::string path_;
  DatabaseContents contents_;
};

// The database hand's rig (its chains and rest offsets, and whether it is mirrored, from how its
// captured fingers curl: core/graft.h CurlAlongPalm), for grafting and retargeting.
HandRig RigOf(const DbHand& hand);

}  // namespace fingersynth
