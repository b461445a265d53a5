// Database files → what opens them: each input is the bytes of an HDF5 file, written to a
// per-process scratch file and opened the two ways the project does:
// - serving (service/service.cc Load): Database::Open (read, verify, deserialize the kNN indexes),
//   the engine on it (Synthesizer::Create, Prewarm), the hands' rigs; then a search of every
//   partition, as QueryNearestSegments does;
// - merging (ingest/merge.cc): ReadDatabaseTables, then every bulk row through DatabaseRowReader.
// Seeds: database files built by fingersynth-ingest (scripts/fuzz.sh).
#include <cstdint>
#include <vector>

#include "fuzz/fuzz_util.h"
#include "index/database.h"
#include "synth/synthesize.h"

namespace fs = fingersynth;

namespace {

void Serve(const std::string& path) {
  absl::StatusOr<std::shared_ptr<const fs::Database>> db = fs::Database::Open(path);
  if (!db.ok()) return;
  const fs::Database& d = **db;
  for (const fs::DbHand& h : d.contents().hands) {
    if (h.present) (void)fs::RigOf(h);
  }
  // One query per partition: the first segment's own raw features (a hit at distance 0) and a
  // zero vector.
  const int dim = d.raw_dim();
  std::vector<float> queries(2 * static_cast<size_t>(dim), 0.0f);
  if (d.contents().num_segments() > 0 &&
      d.contents().raw_features.size() >= static_cast<size_t>(dim)) {
    std::copy(d.contents().raw_features.begin(), d.contents().raw_features.begin() + dim,
              queries.begin());
  }
  for (int p = 0; p < static_cast<int>(d.contents().partitions.size()); ++p) {
    fs::DatabaseSearchResult result;
    const absl::Status s = d.Search(p, queries.data(), 2, dim, 5, &result);
    FS_FUZZ_CHECK(s.ok(), "search of partition %d of an opened database: %s", p,
                  std::string(s.message()).c_str());
  }
  absl::StatusOr<std::shared_ptr<const fs::synth::Synthesizer>> engine =
      fs::synth::Synthesizer::Create(*db);
  if (engine.ok()) (void)(*engine)->Prewarm();
}

void Merge(const std::string& path) {
  fs::StreamedRows rows;
  absl::StatusOr<fs::DatabaseContents> tables = fs::ReadDatabaseTables(path, &rows);
  if (!tables.ok()) return;
  absl::StatusOr<std::unique_ptr<fs::DatabaseRowReader>> reader =
      fs::DatabaseRowReader::Open(path, *tables);
  if (!reader.ok()) return;
  for (int side = 0; side < 2; ++side) {
    fs::DbHand hand;
    hand.variants.resize(tables->classes.size());
    (void)(*reader)->Append(side, 0, rows.frames[side], 0, rows.variant_rows[side], &hand);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const fs::fuzz::ScratchFile file("db", ".h5");
  file.Write(data, size);
  Serve(file.path());
  Merge(file.path());
  return 0;
}
