#include "index/database.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <type_traits>

#include "core/file_io.h"
#include "core/hash.h"
#include "core/json_util.h"
#include "index/h5_file.h"
#include "index/knn_registry.h"

namespace fingersynth {

namespace {

constexpr const char* kHandGroups[2] = {"/hands/left", "/hands/right"};

using h5::ExpectedShape;
using h5::kAnyDim;

std::vector<uint64_t> Dims(std::initializer_list<int64_t> d) {
  std::vector<uint64_t> out;
  for (int64_t x : d) out.push_back(static_cast<uint64_t>(x));
  return out;
}

absl::StatusOr<std::string> ReadText(const h5::H5Reader& r, const std::string& path) {
  FS_ASSIGN_OR_RETURN(auto a, r.ReadDataset<uint8_t>(path, ExpectedShape{1, {}}));
  return std::string(a.data.begin(), a.data.end());
}

}  // namespace

std::string KnnParamsToJson(const KnnParams& p) {
  nlohmann::json j = {{"backend", p.backend},     {"trees", p.trees},
                      {"checks", p.checks},       {"seed", p.seed},
                      {"branching", p.branching}, {"iterations", p.iterations}};
  // Written only when used, so that the JSON of the other backends reads as before.
  if (p.backend == KnnParams::kHnsw) {
    j["hnsw_m"] = p.hnsw_m;
    j["hnsw_ef_construction"] = p.hnsw_ef_construction;
    j["hnsw_ef_search"] = p.hnsw_ef_search;
  }
  return j.dump();
}

absl::StatusOr<KnnParams> KnnParamsFromJson(const nlohmann::json& j, const std::string& name) {
  KnnParams p;
  JsonFields f(j, name);
  FS_RETURN_IF_ERROR(f.String("backend", &p.backend));
  FS_RETURN_IF_ERROR(WithContext(KnnBackendByName(p.backend).status(), f.Context("backend")));
  int seed = 1;
  FS_RETURN_IF_ERROR(f.Integer("trees", &p.trees, 1, 64));
  FS_RETURN_IF_ERROR(f.Integer("checks", &p.checks, 1, 1 << 30));
  FS_RETURN_IF_ERROR(f.Integer("seed", &seed, 0, std::numeric_limits<int>::max()));
  FS_RETURN_IF_ERROR(f.Integer("branching", &p.branching, 2, 1024));
  FS_RETURN_IF_ERROR(f.Integer("iterations", &p.iterations, 1, 1000));
  FS_RETURN_IF_ERROR(f.Integer("hnsw_m", &p.hnsw_m, 2, 200));
  FS_RETURN_IF_ERROR(f.Integer("hnsw_ef_construction", &p.hnsw_ef_construction, 1, 10000));
  FS_RETURN_IF_ERROR(f.Integer("hnsw_ef_search", &p.hnsw_ef_search, 1, 10000));
  FS_RETURN_IF_ERROR(f.Finish());
  p.seed = static_cast<uint32_t>(seed);
  FS_RETURN_IF_ERROR(WithContext(p.Validate(), name));
  return p;
}

namespace {

// Segment table columns, in file order.
struct SegmentColumn {
  const char* name;
  int32_t DbSegment::*field;
};
constexpr SegmentColumn kSegmentColumns[] = {
    {"hand", &DbSegment::hand},
    {"take", &DbSegment::take},
    {"frame_begin", &DbSegment::frame_begin},
    {"frame_end", &DbSegment::frame_end},
    {"row_begin", &DbSegment::row_begin},
    {"class", &DbSegment::class_id},
    {"variant_row", &DbSegment::variant_row},
    {"previous", &DbSegment::previous},
    {"next", &DbSegment::next},
};

bool AllFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// DatabaseStreamWriter

struct DatabaseStreamWriter::Impl {
  // A dataset written, for the verification: its path, row count, row size and the FNV-1a hash of
  // its bytes in order (appendable datasets hash as they grow).
  struct Written {
    std::string path;
    size_t elem_size = 0;
    char dtype = 'f';  // f float, d double, i int32, l int64, b uint8
    uint64_t rows = 0, row_elems = 1;
    uint64_t hash = kFnvOffsetBasis;
  };
  // A hand's layout as fixed by its first Flush.
  struct HandLayout {
    bool created = false;
    int64_t joints = 0, sensors = 0;
    bool tips = false;
  };
  std::string path;
  std::optional<h5::H5Writer> w;
  std::vector<Written> written;
  std::map<std::string, size_t> appendable;  // path → index into written
  std::array<HandLayout, 2> hands;
  int64_t num_classes = -1;
  std::vector<std::string> class_names;
  StreamedRows streamed;
  bool finished = false;

  template <typename T>
  static char Code() {
    if constexpr (std::is_same_v<T, float>) return 'f';
    if constexpr (std::is_same_v<T, double>) return 'd';
    if constexpr (std::is_same_v<T, int32_t>) return 'i';
    if constexpr (std::is_same_v<T, int64_t>) return 'l';
    return 'b';
  }

  template <typename T>
  absl::Status Put(const std::string& p, const T* data, const std::vector<uint64_t>& dims) {
    FS_RETURN_IF_ERROR(w->WriteDataset<T>(p, data, dims));
    Written x{p, sizeof(T), Code<T>(), dims.empty() ? 1 : dims[0], 1, kFnvOffsetBasis};
    for (size_t i = 1; i < dims.size(); ++i) x.row_elems *= dims[i];
    x.hash = Fnv1a(data, x.rows * x.row_elems * sizeof(T));
    written.push_back(std::move(x));
    return absl::OkStatus();
  }
  template <typename T>
  absl::Status Put(const std::string& p, const std::vector<T>& v,
                   const std::vector<uint64_t>& dims) {
    return Put<T>(p, v.data(), dims);
  }
  absl::Status PutText(const std::string& p, const std::string& text) {
    return Put<uint8_t>(p, reinterpret_cast<const uint8_t*>(text.data()),
                        Dims({static_cast<int64_t>(text.size())}));
  }
  absl::Status MakeAppendable(const std::string& p, const std::vector<uint64_t>& row_dims) {
    FS_RETURN_IF_ERROR(w->CreateAppendable<float>(p, row_dims));
    Written x{p, sizeof(float), 'f', 0, 1, kFnvOffsetBasis};
    for (uint64_t d : row_dims) x.row_elems *= d;
    appendable[p] = written.size();
    written.push_back(std::move(x));
    return absl::OkStatus();
  }
  // Appends rows of floats (checked finite first: `what` names them in the error).
  absl::Status Append(const std::string& p, const std::vector<float>& v) {
    Written& x = written[appendable.at(p)];
    if (v.size() % x.row_elems != 0) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": ", p, ": ", v.size(), " values are not whole rows of ", x.row_elems));
    }
    if (!AllFinite(v)) return absl::InvalidArgumentError(path + ": " + p + ": non-finite values");
    const uint64_t rows = v.size() / x.row_elems;
    FS_RETURN_IF_ERROR(w->AppendRows<float>(p, v.data(), rows));
    x.hash = Fnv1a(v.data(), v.size() * sizeof(float), x.hash);
    x.rows += rows;
    return absl::OkStatus();
  }

  // Fixes the class catalog and a hand's layout at its first flush, creating its datasets.
  absl::Status EnsureHand(const DatabaseContents& c, int hi) {
    const DbHand& h = c.hands[hi];
    const std::string g = kHandGroups[hi];
    if (num_classes < 0) {
      num_classes = static_cast<int64_t>(c.classes.size());
      for (const DbClass& k : c.classes) class_names.push_back(k.name);
    } else if (static_cast<int64_t>(c.classes.size()) != num_classes) {
      return absl::InvalidArgumentError(path + ": the class catalog changed while streaming");
    }
    HandLayout& l = hands[hi];
    const int64_t j = h.num_joints();
    const bool tips = !h.tip_clearance.empty();
    if (l.created) {
      if (j != l.joints || h.num_contact_sensors != l.sensors ||
          (tips != l.tips && !(h.tip_clearance.empty() && h.rotations.empty()))) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": ", g, ": the hand's layout changed while streaming"));
      }
      return absl::OkStatus();
    }
    if (static_cast<int64_t>(h.variants.size()) != num_classes) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ": ", g, ": ", h.variants.size(), " variant sets for ", num_classes, " classes"));
    }
    l = {true, j, h.num_contact_sensors, tips};
    FS_RETURN_IF_ERROR(w->CreateGroup(g));
    FS_RETURN_IF_ERROR(MakeAppendable(g + "/rotations", Dims({j, 4})));
    FS_RETURN_IF_ERROR(MakeAppendable(g + "/wrist_position", Dims({3})));
    FS_RETURN_IF_ERROR(MakeAppendable(g + "/wrist_rotation", Dims({4})));
    if (tips) FS_RETURN_IF_ERROR(MakeAppendable(g + "/tip_clearance", Dims({kNumFingers})));
    if (l.sensors > 0) {
      FS_RETURN_IF_ERROR(MakeAppendable(g + "/contact_sensors", Dims({l.sensors})));
    }
    FS_RETURN_IF_ERROR(w->CreateGroup(g + "/variants"));
    for (const std::string& name : class_names) {
      const std::string vg = g + "/variants/" + name;
      FS_RETURN_IF_ERROR(w->CreateGroup(vg));
      FS_RETURN_IF_ERROR(MakeAppendable(vg + "/rotations", Dims({j, 4})));
      FS_RETURN_IF_ERROR(MakeAppendable(vg + "/change", {}));
      FS_RETURN_IF_ERROR(MakeAppendable(vg + "/depth_before", {}));
      FS_RETURN_IF_ERROR(MakeAppendable(vg + "/depth_after", {}));
    }
    return absl::OkStatus();
  }

  // Appends the in-memory rows of every present hand (not clearing them).
  absl::Status AppendRowsOf(const DatabaseContents& c) {
    for (int hi = 0; hi < 2; ++hi) {
      const DbHand& h = c.hands[hi];
      if (!h.present) continue;
      FS_RETURN_IF_ERROR(EnsureHand(c, hi));
      const std::string g = kHandGroups[hi];
      const uint64_t j4 = static_cast<uint64_t>(h.num_joints()) * 4;
      const uint64_t rows = j4 == 0 ? 0 : h.rotations.size() / j4;
      if (h.rotations.size() != rows * j4 || h.wrist_position.size() != rows * 3 ||
          h.wrist_rotation.size() != rows * 4 ||
          h.tip_clearance.size() != (hands[hi].tips ? rows * kNumFingers : 0) ||
          h.contact_sensors.size() != rows * static_cast<uint64_t>(hands[hi].sensors)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": ", g, ": per-frame arrays disagree in length"));
      }
      for (float t : h.tip_clearance) {
        if (!(std::abs(t) <= kTipClearanceCap)) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": ", g, "/tip_clearance: values outside ±1 m or not finite"));
        }
      }
      FS_RETURN_IF_ERROR(Append(g + "/rotations", h.rotations));
      FS_RETURN_IF_ERROR(Append(g + "/wrist_position", h.wrist_position));
      FS_RETURN_IF_ERROR(Append(g + "/wrist_rotation", h.wrist_rotation));
      if (hands[hi].tips) FS_RETURN_IF_ERROR(Append(g + "/tip_clearance", h.tip_clearance));
      if (hands[hi].sensors > 0) {
        FS_RETURN_IF_ERROR(Append(g + "/contact_sensors", h.contact_sensors));
      }
      uint64_t vrows = 0;
      for (size_t k = 0; k < h.variants.size(); ++k) {
        const DbVariant& v = h.variants[k];
        const uint64_t n = v.change.size();
        if (k == 0) vrows = n;
        const std::string vg = g + "/variants/" + class_names[k];
        if (n != vrows || v.rotations.size() != n * j4 || v.depth_before.size() != n ||
            v.depth_after.size() != n) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": ", vg, ": wrong lengths"));
        }
        FS_RETURN_IF_ERROR(Append(vg + "/rotations", v.rotations));
        FS_RETURN_IF_ERROR(Append(vg + "/change", v.change));
        FS_RETURN_IF_ERROR(Append(vg + "/depth_before", v.depth_before));
        FS_RETURN_IF_ERROR(Append(vg + "/depth_after", v.depth_after));
      }
      streamed.frames[hi] += static_cast<int64_t>(rows);
      streamed.variant_rows[hi] += static_cast<int64_t>(vrows);
    }
    return absl::OkStatus();
  }

  absl::Status WriteRest(const DatabaseContents& c);
  absl::Status Verify() const;
};

absl::Status DatabaseStreamWriter::Impl::WriteRest(const DatabaseContents& c) {
  h5::H5Writer& out = *w;
  // Root attributes.
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "format", kDatabaseFormat));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "format_version_major", kDatabaseVersionMajor));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "format_version_minor", kDatabaseVersionMinor));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "build_id", c.build_id));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "build_time", c.build_time));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "generator", c.generator));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "manifest_hash", c.manifest_hash));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "feature_spec", c.features.ToJson()));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "index_params", KnnParamsToJson(c.knn)));
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "hand_model", c.hand_model_json));
  FS_RETURN_IF_ERROR(out.WriteAttribute(
      "/", "feature_hash",
      HexHash(HashFloatMatrix(c.raw_features, c.num_segments(), c.features.raw_dim()))));
  nlohmann::json skeleton = nlohmann::json::object();
  for (const DbHand& h : c.hands) {
    if (!h.present) continue;
    skeleton[SideName(h.side)] = {
        {"wrist", h.wrist}, {"joints", h.joints}, {"chain_lengths", h.chain_lengths}};
  }
  FS_RETURN_IF_ERROR(out.WriteAttribute("/", "skeleton", skeleton.dump()));

  FS_RETURN_IF_ERROR(out.CreateGroup("/build"));
  FS_RETURN_IF_ERROR(PutText("/build/manifest_json", c.manifest_json));
  FS_RETURN_IF_ERROR(PutText("/build/params_json", c.build_params_json));

  // Takes and classes.
  FS_RETURN_IF_ERROR(out.CreateGroup("/takes"));
  nlohmann::json takes = nlohmann::json::array();
  std::vector<int32_t> frames;
  std::vector<double> frame_time;
  for (const DbTake& t : c.takes) {
    takes.push_back({{"name", t.name}, {"source", t.source}});
    frames.push_back(t.frames);
    frame_time.push_back(t.frame_time);
  }
  const int64_t num_takes = static_cast<int64_t>(c.takes.size());
  FS_RETURN_IF_ERROR(PutText("/takes/catalog_json", takes.dump()));
  FS_RETURN_IF_ERROR(Put("/takes/frames", frames, Dims({num_takes})));
  FS_RETURN_IF_ERROR(Put("/takes/frame_time", frame_time, Dims({num_takes})));

  FS_RETURN_IF_ERROR(out.CreateGroup("/classes"));
  nlohmann::json classes = nlohmann::json::array();
  std::vector<double> centres;
  for (const DbClass& k : c.classes) {
    classes.push_back({{"name", k.name}, {"mesh", k.mesh}});
    centres.insert(centres.end(), k.centre.begin(), k.centre.end());
  }
  const int64_t num_classes = static_cast<int64_t>(c.classes.size());
  FS_RETURN_IF_ERROR(PutText("/classes/catalog_json", classes.dump()));
  FS_RETURN_IF_ERROR(Put("/classes/centre", centres, Dims({num_classes, 3})));

  // Hands: what is not streamed.
  for (int hi = 0; hi < 2; ++hi) {
    const DbHand& h = c.hands[hi];
    if (!h.present) continue;
    const std::string g = kHandGroups[hi];
    const int64_t f = h.num_frames(), j = h.num_joints();
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "wrist", h.wrist));
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "joints", nlohmann::json(h.joints).dump()));
    FS_RETURN_IF_ERROR(out.WriteAttribute(
        g, "chain_lengths", std::vector<int64_t>(h.chain_lengths.begin(), h.chain_lengths.end())));
    FS_RETURN_IF_ERROR(Put(g + "/rest_offsets", h.rest_offsets, Dims({j, 3})));
    FS_RETURN_IF_ERROR(Put(g + "/frame_take", h.frame_take, Dims({f})));
    FS_RETURN_IF_ERROR(Put(g + "/frame_index", h.frame_index, Dims({f})));
    FS_RETURN_IF_ERROR(Put(g + "/frame_segment", h.frame_segment, Dims({f})));
  }

  // Segments.
  FS_RETURN_IF_ERROR(out.CreateGroup("/segments"));
  const int64_t s = c.num_segments();
  std::vector<int32_t> column(s);
  for (const SegmentColumn& col : kSegmentColumns) {
    for (int64_t i = 0; i < s; ++i) column[i] = c.segments[i].*col.field;
    FS_RETURN_IF_ERROR(Put(std::string("/segments/") + col.name, column, Dims({s})));
  }
  for (int64_t i = 0; i < s; ++i) column[i] = static_cast<int32_t>(c.segments[i].kind);
  FS_RETURN_IF_ERROR(Put("/segments/kind", column, Dims({s})));

  // Features and indices.
  FS_RETURN_IF_ERROR(out.CreateGroup("/features"));
  FS_RETURN_IF_ERROR(Put("/features/raw", c.raw_features, Dims({s, c.features.raw_dim()})));
  FS_RETURN_IF_ERROR(out.CreateGroup("/index"));
  for (const DbPartition& p : c.partitions) {
    const std::string g = "/index/" + p.name();
    const int64_t n = static_cast<int64_t>(p.segments.size());
    const int64_t raw = p.projection.raw_dim, dim = p.projection.dim;
    FS_RETURN_IF_ERROR(out.CreateGroup(g));
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "hand", static_cast<int64_t>(p.hand)));
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "kind", SegmentKindName(p.kind)));
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "dim", dim));
    FS_RETURN_IF_ERROR(out.WriteAttribute(g, "kept_variance", p.projection.kept_variance));
    FS_RETURN_IF_ERROR(
        out.WriteAttribute(g, "feature_hash", HexHash(HashFloatMatrix(p.features, n, dim))));
    FS_RETURN_IF_ERROR(Put(g + "/segments", p.segments, Dims({n})));
    FS_RETURN_IF_ERROR(Put(g + "/mean", p.projection.mean, Dims({raw})));
    FS_RETURN_IF_ERROR(
        Put(g + "/basis", p.projection.basis, Dims({raw, p.projection.basis.empty() ? 0 : dim})));
    FS_RETURN_IF_ERROR(Put(g + "/features", p.features, Dims({n, dim})));
    FS_RETURN_IF_ERROR(Put<uint8_t>(g + "/knn", reinterpret_cast<const uint8_t*>(p.knn_blob.data()),
                                    Dims({static_cast<int64_t>(p.knn_blob.size())})));
  }
  return absl::OkStatus();
}

// Reads every dataset written back in slabs of at most kVerifySlabBytes and compares its rows
// and hash with what was written.
absl::Status DatabaseStreamWriter::Impl::Verify() const {
  constexpr uint64_t kVerifySlabBytes = uint64_t{16} << 20;
  FS_ASSIGN_OR_RETURN(h5::H5Reader r, h5::H5Reader::Open(path));
  for (const Written& x : written) {
    FS_ASSIGN_OR_RETURN(h5::ObjectInfo info, r.Describe(x.path));
    uint64_t stored_elems = 1;
    for (uint64_t d : info.dims) stored_elems *= d;
    if (info.dims.empty() || info.dims[0] != x.rows || stored_elems != x.rows * x.row_elems) {
      return absl::DataLossError(absl::StrCat(path, ": ", x.path, ": verification found ",
                                              info.dims.empty() ? 0 : info.dims[0], " rows, wrote ",
                                              x.rows));
    }
    const uint64_t slab =
        std::max<uint64_t>(1, kVerifySlabBytes / std::max<uint64_t>(1, x.row_elems * x.elem_size));
    uint64_t h = kFnvOffsetBasis;
    auto hash_rows = [&](auto tag, uint64_t r0, uint64_t n) -> absl::Status {
      using T = decltype(tag);
      FS_ASSIGN_OR_RETURN(auto a, r.ReadRows<T>(x.path, r0, n));
      h = Fnv1a(a.data.data(), a.data.size() * sizeof(T), h);
      return absl::OkStatus();
    };
    for (uint64_t r0 = 0; r0 < x.rows; r0 += slab) {
      const uint64_t n = std::min(slab, x.rows - r0);
      switch (x.dtype) {
        case 'f':
          FS_RETURN_IF_ERROR(hash_rows(float{}, r0, n));
          break;
        case 'd':
          FS_RETURN_IF_ERROR(hash_rows(double{}, r0, n));
          break;
        case 'i':
          FS_RETURN_IF_ERROR(hash_rows(int32_t{}, r0, n));
          break;
        case 'l':
          FS_RETURN_IF_ERROR(hash_rows(int64_t{}, r0, n));
          break;
        default:
          FS_RETURN_IF_ERROR(hash_rows(uint8_t{}, r0, n));
          break;
      }
    }
    if (h != x.hash) {
      return absl::DataLossError(
          absl::StrCat(path, ": ", x.path, ": verification read back other bytes than written"));
    }
  }
  return absl::OkStatus();
}

DatabaseStreamWriter::DatabaseStreamWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DatabaseStreamWriter::~DatabaseStreamWriter() = default;

absl::StatusOr<std::unique_ptr<DatabaseStreamWriter>> DatabaseStreamWriter::Create(
    const std::string& path) {
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  FS_ASSIGN_OR_RETURN(h5::H5Writer w, h5::H5Writer::Create(path));
  impl->w.emplace(std::move(w));
  FS_RETURN_IF_ERROR(impl->w->CreateGroup("/hands"));
  return std::unique_ptr<DatabaseStreamWriter>(new DatabaseStreamWriter(std::move(impl)));
}

const StreamedRows& DatabaseStreamWriter::streamed() const { return impl_->streamed; }

absl::Status DatabaseStreamWriter::Flush(DatabaseContents* c) {
  if (impl_->finished) return absl::FailedPreconditionError(impl_->path + ": already finished");
  FS_RETURN_IF_ERROR(impl_->AppendRowsOf(*c));
  for (DbHand& h : c->hands) {
    if (!h.present) continue;
    for (std::vector<float>* v : {&h.rotations, &h.wrist_position, &h.wrist_rotation,
                                  &h.tip_clearance, &h.contact_sensors}) {
      std::vector<float>().swap(*v);
    }
    for (DbVariant& v : h.variants) v = DbVariant();
  }
  return absl::OkStatus();
}

absl::Status DatabaseStreamWriter::Finish(const DatabaseContents& c) {
  if (impl_->finished) return absl::FailedPreconditionError(impl_->path + ": already finished");
  impl_->finished = true;
  FS_RETURN_IF_ERROR(WithContext(c.Validate(&impl_->streamed), impl_->path));
  FS_RETURN_IF_ERROR(impl_->AppendRowsOf(c));
  FS_RETURN_IF_ERROR(impl_->WriteRest(c));
  FS_RETURN_IF_ERROR(impl_->w->Close());
  impl_->w.reset();
  return impl_->Verify();
}

namespace {

template <typename T>
absl::StatusOr<std::vector<T>> Read(const h5::H5Reader& r, const std::string& path,
                                    std::vector<int64_t> dims) {
  FS_ASSIGN_OR_RETURN(auto a, r.ReadDataset<T>(path, ExpectedShape{-1, std::move(dims)}));
  return std::move(a.data);
}

// The dims of a dataset, checked against `expected` (kAnyDim: any), without reading it.
absl::StatusOr<std::vector<uint64_t>> Shape(const h5::H5Reader& r, const std::string& path,
                                            const std::string& dataset,
                                            const std::vector<int64_t>& expected) {
  FS_ASSIGN_OR_RETURN(h5::ObjectInfo info, r.Describe(dataset));
  bool ok = !info.is_group && info.dtype == "float32" && info.dims.size() == expected.size();
  for (size_t i = 0; ok && i < expected.size(); ++i) {
    ok = expected[i] == kAnyDim || static_cast<int64_t>(info.dims[i]) == expected[i];
  }
  if (!ok) return absl::DataLossError(path + ": " + dataset + ": not the float32 shape expected");
  return info.dims;
}

// bulk = false: the hands' per-frame float arrays and variant arrays are not read (only their
// shapes checked); *in_file gets their row counts.
absl::StatusOr<DatabaseContents> ReadContents(const std::string& path, bool bulk = true,
                                              StreamedRows* in_file = nullptr) {
  FS_ASSIGN_OR_RETURN(h5::H5Reader r, h5::H5Reader::Open(path));
  DatabaseContents c;
  // Format first: an unknown major version must be reported as such, not as a missing dataset.
  FS_ASSIGN_OR_RETURN(const std::string format, r.ReadAttributeString("/", "format"));
  if (format != kDatabaseFormat) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a fingersynth database (format \"",
                                                   format, "\", expected \"", kDatabaseFormat,
                                                   "\")"));
  }
  FS_ASSIGN_OR_RETURN(const int64_t major, r.ReadAttributeInt64("/", "format_version_major"));
  FS_ASSIGN_OR_RETURN(const int64_t minor, r.ReadAttributeInt64("/", "format_version_minor"));
  if (major != kDatabaseVersionMajor) {
    return absl::UnimplementedError(absl::StrCat(path, ": database format version ", major, ".",
                                                 minor, " is not readable by this build (",
                                                 kDatabaseVersionMajor, ".", kDatabaseVersionMinor,
                                                 "); rebuild it with fingersynth-ingest"));
  }
  FS_ASSIGN_OR_RETURN(c.build_id, r.ReadAttributeString("/", "build_id"));
  FS_ASSIGN_OR_RETURN(c.build_time, r.ReadAttributeString("/", "build_time"));
  FS_ASSIGN_OR_RETURN(c.generator, r.ReadAttributeString("/", "generator"));
  FS_ASSIGN_OR_RETURN(c.manifest_hash, r.ReadAttributeString("/", "manifest_hash"));
  FS_ASSIGN_OR_RETURN(c.hand_model_json, r.ReadAttributeString("/", "hand_model"));
  FS_ASSIGN_OR_RETURN(const std::string spec_json, r.ReadAttributeString("/", "feature_spec"));
  FS_ASSIGN_OR_RETURN(c.features, FeatureSpec::FromJson(spec_json, path + ": @feature_spec"));
  FS_ASSIGN_OR_RETURN(const std::string knn_json, r.ReadAttributeString("/", "index_params"));
  FS_ASSIGN_OR_RETURN(nlohmann::json knn, ParseJson(knn_json, path + ": @index_params"));
  FS_ASSIGN_OR_RETURN(c.knn, KnnParamsFromJson(knn, path + ": @index_params"));
  FS_ASSIGN_OR_RETURN(const std::string feature_hash, r.ReadAttributeString("/", "feature_hash"));
  FS_ASSIGN_OR_RETURN(c.manifest_json, ReadText(r, "/build/manifest_json"));
  FS_ASSIGN_OR_RETURN(c.build_params_json, ReadText(r, "/build/params_json"));

  // Takes.
  FS_ASSIGN_OR_RETURN(const std::string takes_text, ReadText(r, "/takes/catalog_json"));
  FS_ASSIGN_OR_RETURN(nlohmann::json takes, ParseJson(takes_text, path + ": /takes/catalog_json"));
  if (!takes.is_array()) return absl::DataLossError(path + ": /takes/catalog_json: not an array");
  const int64_t num_takes = static_cast<int64_t>(takes.size());
  FS_ASSIGN_OR_RETURN(auto frames, Read<int32_t>(r, "/takes/frames", {num_takes}));
  FS_ASSIGN_OR_RETURN(auto frame_time, Read<double>(r, "/takes/frame_time", {num_takes}));
  for (int64_t i = 0; i < num_takes; ++i) {
    const nlohmann::json& t = takes[i];
    if (!t.is_object() || !t.contains("name") || !t["name"].is_string() || !t.contains("source") ||
        !t["source"].is_string()) {
      return absl::DataLossError(absl::StrCat(path, ": /takes/catalog_json[", i, "]: malformed"));
    }
    c.takes.push_back(
        {t["name"].get<std::string>(), t["source"].get<std::string>(), frames[i], frame_time[i]});
  }

  // Classes.
  FS_ASSIGN_OR_RETURN(const std::string classes_text, ReadText(r, "/classes/catalog_json"));
  FS_ASSIGN_OR_RETURN(nlohmann::json classes,
                      ParseJson(classes_text, path + ": /classes/catalog_json"));
  if (!classes.is_array()) {
    return absl::DataLossError(path + ": /classes/catalog_json: not an array");
  }
  const int64_t num_classes = static_cast<int64_t>(classes.size());
  FS_ASSIGN_OR_RETURN(auto centres, Read<double>(r, "/classes/centre", {num_classes, 3}));
  for (int64_t i = 0; i < num_classes; ++i) {
    const nlohmann::json& k = classes[i];
    if (!k.is_object() || !k.contains("name") || !k["name"].is_string() || !k.contains("mesh") ||
        !k["mesh"].is_string()) {
      return absl::DataLossError(absl::StrCat(path, ": /classes/catalog_json[", i, "]: malformed"));
    }
    c.classes.push_back({k["name"].get<std::string>(),
                         k["mesh"].get<std::string>(),
                         {centres[3 * i], centres[3 * i + 1], centres[3 * i + 2]}});
  }

  // Hands.
  for (int hi = 0; hi < 2; ++hi) {
    DbHand& h = c.hands[hi];
    h.side = hi == 0 ? Side::kLeft : Side::kRight;
    const std::string g = kHandGroups[hi];
    if (!r.Exists(g)) continue;
    h.present = true;
    FS_ASSIGN_OR_RETURN(h.wrist, r.ReadAttributeString(g, "wrist"));
    FS_ASSIGN_OR_RETURN(const std::string joints_text, r.ReadAttributeString(g, "joints"));
    FS_ASSIGN_OR_RETURN(nlohmann::json joints,
                        ParseJson(joints_text, path + ": " + g + " @joints"));
    if (!joints.is_array()) return absl::DataLossError(path + ": " + g + " @joints: not an array");
    for (const auto& j : joints) {
      if (!j.is_string()) return absl::DataLossError(path + ": " + g + " @joints: not strings");
      h.joints.push_back(j.get<std::string>());
    }
    FS_ASSIGN_OR_RETURN(auto chains, r.ReadAttributeInt64s(g, "chain_lengths"));
    if (chains.size() != kNumFingers) {
      return absl::DataLossError(path + ": " + g + " @chain_lengths: expected 5 values");
    }
    int64_t total = 0;
    for (int f = 0; f < kNumFingers; ++f) {
      if (chains[f] < 1 || chains[f] > 5) {
        return absl::DataLossError(path + ": " + g + " @chain_lengths: out of range");
      }
      h.chain_lengths[f] = static_cast<int>(chains[f]);
      total += chains[f];
    }
    const int64_t j = static_cast<int64_t>(h.joints.size());
    if (total != j) {
      return absl::DataLossError(path + ": " + g + ": chain lengths do not add up to the joints");
    }
    FS_ASSIGN_OR_RETURN(h.rest_offsets, Read<float>(r, g + "/rest_offsets", {j, 3}));
    FS_ASSIGN_OR_RETURN(h.frame_take, Read<int32_t>(r, g + "/frame_take", {kAnyDim}));
    const int64_t f = static_cast<int64_t>(h.frame_take.size());
    FS_ASSIGN_OR_RETURN(h.frame_index, Read<int32_t>(r, g + "/frame_index", {f}));
    FS_ASSIGN_OR_RETURN(h.frame_segment, Read<int32_t>(r, g + "/frame_segment", {f}));
    // The float arrays: read, or (bulk = false) their shapes checked.
    auto floats = [&](const std::string& name, std::vector<int64_t> dims,
                      std::vector<float>* into) -> absl::StatusOr<std::vector<uint64_t>> {
      if (bulk) {
        FS_ASSIGN_OR_RETURN(auto a, r.ReadDataset<float>(name, ExpectedShape{-1, dims}));
        *into = std::move(a.data);
        return a.dims;
      }
      return Shape(r, path, name, dims);
    };
    FS_RETURN_IF_ERROR(floats(g + "/rotations", {f, j, 4}, &h.rotations).status());
    FS_RETURN_IF_ERROR(floats(g + "/wrist_position", {f, 3}, &h.wrist_position).status());
    FS_RETURN_IF_ERROR(floats(g + "/wrist_rotation", {f, 4}, &h.wrist_rotation).status());
    // 1.1 added the tip clearances and contact sensors (optional: 1.0 files and hands written
    // without them have none).
    if (minor >= 1 && r.Exists(g + "/tip_clearance")) {
      FS_RETURN_IF_ERROR(floats(g + "/tip_clearance", {f, kNumFingers}, &h.tip_clearance).status());
    }
    if (minor >= 1 && r.Exists(g + "/contact_sensors")) {
      FS_ASSIGN_OR_RETURN(auto dims,
                          floats(g + "/contact_sensors", {f, kAnyDim}, &h.contact_sensors));
      h.num_contact_sensors = static_cast<int>(dims[1]);
    }
    h.variants.resize(c.classes.size());
    for (size_t k = 0; k < c.classes.size(); ++k) {
      const std::string vg = g + "/variants/" + c.classes[k].name;
      DbVariant& var = h.variants[k];
      FS_ASSIGN_OR_RETURN(auto change_dims, floats(vg + "/change", {kAnyDim}, &var.change));
      const int64_t v = static_cast<int64_t>(change_dims[0]);
      if (k == 0) h.num_variant_rows = static_cast<int>(v);
      if (v != h.num_variant_rows) {
        return absl::DataLossError(path + ": " + vg +
                                   ": variant row counts differ between classes");
      }
      FS_RETURN_IF_ERROR(floats(vg + "/rotations", {v, j, 4}, &var.rotations).status());
      FS_RETURN_IF_ERROR(floats(vg + "/depth_before", {v}, &var.depth_before).status());
      FS_RETURN_IF_ERROR(floats(vg + "/depth_after", {v}, &var.depth_after).status());
    }
    if (in_file != nullptr) {
      in_file->frames[hi] = bulk ? 0 : f;
      in_file->variant_rows[hi] = bulk ? 0 : h.num_variant_rows;
    }
  }

  // Segments.
  FS_ASSIGN_OR_RETURN(auto kinds, Read<int32_t>(r, "/segments/kind", {kAnyDim}));
  const int64_t s = static_cast<int64_t>(kinds.size());
  c.segments.resize(s);
  for (int64_t i = 0; i < s; ++i) {
    if (kinds[i] != 0 && kinds[i] != 1) {
      return absl::DataLossError(absl::StrCat(path, ": /segments/kind[", i, "]: ", kinds[i],
                                              " is neither 0 (free) nor 1 (interaction)"));
    }
    c.segments[i].kind = static_cast<SegmentKind>(kinds[i]);
  }
  for (const SegmentColumn& col : kSegmentColumns) {
    FS_ASSIGN_OR_RETURN(auto values, Read<int32_t>(r, std::string("/segments/") + col.name, {s}));
    for (int64_t i = 0; i < s; ++i) c.segments[i].*col.field = values[i];
  }

  // Features and partitions.
  FS_ASSIGN_OR_RETURN(c.raw_features, Read<float>(r, "/features/raw", {s, c.features.raw_dim()}));
  if (HexHash(HashFloatMatrix(c.raw_features, s, c.features.raw_dim())) != feature_hash) {
    return absl::DataLossError(path + ": /features/raw does not match the root @feature_hash");
  }
  FS_ASSIGN_OR_RETURN(auto names, r.ListGroup("/index"));
  for (const std::string& name : names) {
    const std::string g = "/index/" + name;
    DbPartition p;
    FS_ASSIGN_OR_RETURN(const int64_t hand, r.ReadAttributeInt64(g, "hand"));
    FS_ASSIGN_OR_RETURN(const std::string kind, r.ReadAttributeString(g, "kind"));
    FS_ASSIGN_OR_RETURN(const int64_t dim, r.ReadAttributeInt64(g, "dim"));
    FS_ASSIGN_OR_RETURN(p.projection.kept_variance, r.ReadAttributeDouble(g, "kept_variance"));
    FS_ASSIGN_OR_RETURN(const std::string hash, r.ReadAttributeString(g, "feature_hash"));
    if (hand != 0 && hand != 1) return absl::DataLossError(path + ": " + g + " @hand: not 0 or 1");
    if (kind != "free" && kind != "interaction") {
      return absl::DataLossError(path + ": " + g + " @kind: unknown kind \"" + kind + "\"");
    }
    const int64_t raw = c.features.raw_dim();
    if (dim < 1 || dim > raw) return absl::DataLossError(path + ": " + g + " @dim: out of range");
    p.hand = static_cast<int32_t>(hand);
    p.kind = kind == "free" ? SegmentKind::kFree : SegmentKind::kInteraction;
    p.projection.raw_dim = static_cast<int>(raw);
    p.projection.dim = static_cast<int>(dim);
    FS_ASSIGN_OR_RETURN(p.segments, Read<int32_t>(r, g + "/segments", {kAnyDim}));
    const int64_t n = static_cast<int64_t>(p.segments.size());
    FS_ASSIGN_OR_RETURN(p.projection.mean, Read<float>(r, g + "/mean", {raw}));
    FS_ASSIGN_OR_RETURN(auto basis, r.ReadDataset<float>(g + "/basis", ExpectedShape{2, {}}));
    if (basis.dims[0] != static_cast<uint64_t>(raw) ||
        (basis.dims[1] != 0 && basis.dims[1] != static_cast<uint64_t>(dim)) ||
        (basis.dims[1] == 0 && dim != raw)) {
      return absl::DataLossError(path + ": " + g + "/basis: shape does not match @dim");
    }
    p.projection.basis = std::move(basis.data);
    FS_ASSIGN_OR_RETURN(p.features, Read<float>(r, g + "/features", {n, dim}));
    if (HexHash(HashFloatMatrix(p.features, n, dim)) != hash) {
      return absl::DataLossError(path + ": " + g + "/features does not match its @feature_hash");
    }
    FS_ASSIGN_OR_RETURN(auto blob, r.ReadDataset<uint8_t>(g + "/knn", ExpectedShape{1, {}}));
    p.knn_blob.assign(blob.data.begin(), blob.data.end());
    if (p.name() != name) {
      return absl::DataLossError(path + ": " + g + ": attributes name partition " + p.name());
    }
    c.partitions.push_back(std::move(p));
  }
  return c;
}

}  // namespace

const char* SegmentKindName(SegmentKind k) {
  return k == SegmentKind::kFree ? "free" : "interaction";
}

std::string DbPartition::name() const {
  return absl::StrCat(hand == 0 ? "left" : "right", "_", SegmentKindName(kind));
}

absl::Status DatabaseContents::Validate(const StreamedRows* streamed) const {
  FS_RETURN_IF_ERROR(features.Validate());
  const int raw = features.raw_dim();
  const int64_t s = num_segments();
  if (static_cast<int64_t>(raw_features.size()) != s * raw) {
    return absl::DataLossError("raw feature matrix does not have one row per segment");
  }
  if (!AllFinite(raw_features)) return absl::DataLossError("raw features are not all finite");
  for (int hi = 0; hi < 2; ++hi) {
    const DbHand& h = hands[hi];
    if (!h.present) continue;
    const std::string g = kHandGroups[hi];
    const size_t f = h.num_frames(), j = h.num_joints();
    // Rows of the float arrays held in memory (all of them unless streamed).
    const int64_t sf = streamed != nullptr ? streamed->frames[hi] : 0;
    const int64_t sv = streamed != nullptr ? streamed->variant_rows[hi] : 0;
    if (sf < 0 || sf > static_cast<int64_t>(f) || sv < 0 || sv > h.num_variant_rows) {
      return absl::DataLossError(g + ": more rows streamed than the tables have");
    }
    const size_t mf = f - static_cast<size_t>(sf);
    const size_t v = static_cast<size_t>(h.num_variant_rows - sv);
    if (h.frame_index.size() != f || h.frame_segment.size() != f ||
        h.rotations.size() != mf * j * 4 || h.wrist_position.size() != mf * 3 ||
        h.wrist_rotation.size() != mf * 4 || h.rest_offsets.size() != j * 3 ||
        (!h.tip_clearance.empty() && h.tip_clearance.size() != mf * kNumFingers) ||
        h.num_contact_sensors < 0 || h.num_contact_sensors > 1024 ||
        h.contact_sensors.size() != mf * h.num_contact_sensors ||
        h.variants.size() != classes.size()) {
      return absl::DataLossError(g + ": per-frame arrays disagree in length");
    }
    if (!AllFinite(h.rotations) || !AllFinite(h.wrist_position) || !AllFinite(h.wrist_rotation)) {
      return absl::DataLossError(g + ": non-finite rotations or wrist poses");
    }
    if (!AllFinite(h.contact_sensors)) {
      return absl::DataLossError(g + "/contact_sensors: non-finite values");
    }
    for (float c : h.tip_clearance) {
      if (!(std::abs(c) <= kTipClearanceCap)) {
        return absl::DataLossError(g + "/tip_clearance: values outside ±1 m or not finite");
      }
    }
    for (size_t i = 0; i < f; ++i) {
      if (h.frame_take[i] < 0 || h.frame_take[i] >= static_cast<int>(takes.size()) ||
          h.frame_index[i] < 0 || h.frame_index[i] >= takes[h.frame_take[i]].frames ||
          h.frame_segment[i] < 0 || h.frame_segment[i] >= s) {
        return absl::DataLossError(
            absl::StrCat(g, ": frame row ", i, " refers outside the tables"));
      }
    }
    for (size_t k = 0; k < h.variants.size(); ++k) {
      const DbVariant& var = h.variants[k];
      if (var.rotations.size() != v * j * 4 || var.change.size() != v ||
          var.depth_before.size() != v || var.depth_after.size() != v) {
        return absl::DataLossError(g + "/variants/" + classes[k].name + ": wrong lengths");
      }
      if (!AllFinite(var.rotations) || !AllFinite(var.change)) {
        return absl::DataLossError(g + "/variants/" + classes[k].name + ": non-finite values");
      }
    }
  }
  for (int64_t i = 0; i < s; ++i) {
    const DbSegment& seg = segments[i];
    const std::string where = absl::StrCat("/segments row ", i);
    if (seg.hand < 0 || seg.hand > 1 || !hands[seg.hand].present) {
      return absl::DataLossError(where + ": no such hand");
    }
    const DbHand& h = hands[seg.hand];
    if (seg.take < 0 || seg.take >= static_cast<int>(takes.size())) {
      return absl::DataLossError(where + ": no such take");
    }
    if (seg.frame_begin < 0 || seg.frame_end <= seg.frame_begin ||
        seg.frame_end > takes[seg.take].frames) {
      return absl::DataLossError(where + ": frames outside the take");
    }
    if (seg.row_begin < 0 || seg.row_begin + seg.length() > h.num_frames()) {
      return absl::DataLossError(where + ": rows outside the hand's frames");
    }
    if (h.frame_take[seg.row_begin] != seg.take ||
        h.frame_index[seg.row_begin] != seg.frame_begin || h.frame_segment[seg.row_begin] != i) {
      return absl::DataLossError(where + ": rows do not match the hand's frame table");
    }
    if (seg.interaction()) {
      if (seg.class_id < 0 || seg.class_id >= static_cast<int>(classes.size())) {
        return absl::DataLossError(where + ": no such class");
      }
      if (seg.variant_row < 0 || seg.variant_row + seg.length() > h.num_variant_rows) {
        return absl::DataLossError(where + ": variant rows out of range");
      }
    } else if (seg.class_id != -1 || seg.variant_row != -1) {
      return absl::DataLossError(where + ": a free segment with a class or variant");
    }
    for (int32_t other : {seg.previous, seg.next}) {
      if (other < -1 || other >= s) return absl::DataLossError(where + ": bad neighbour id");
    }
  }
  for (const DbPartition& p : partitions) {
    const std::string g = "/index/" + p.name();
    if (p.projection.raw_dim != raw || p.projection.mean.size() != static_cast<size_t>(raw) ||
        p.features.size() != p.segments.size() * static_cast<size_t>(p.projection.dim)) {
      return absl::DataLossError(g + ": wrong shapes");
    }
    for (int32_t id : p.segments) {
      if (id < 0 || id >= s || segments[id].hand != p.hand || segments[id].kind != p.kind) {
        return absl::DataLossError(absl::StrCat(g, ": segment ", id, " does not belong here"));
      }
    }
  }
  return absl::OkStatus();
}

absl::Status BuildPartitions(DatabaseContents* c) {
  c->partitions.clear();
  const int raw = c->features.raw_dim();
  for (int hand = 0; hand < 2; ++hand) {
    for (SegmentKind kind : {SegmentKind::kFree, SegmentKind::kInteraction}) {
      DbPartition p;
      p.hand = hand;
      p.kind = kind;
      std::vector<float> x;
      for (int i = 0; i < c->num_segments(); ++i) {
        const DbSegment& s = c->segments[i];
        if (s.hand != hand || s.kind != kind) continue;
        p.segments.push_back(i);
        x.insert(x.end(), c->raw_features.begin() + static_cast<size_t>(i) * raw,
                 c->raw_features.begin() + static_cast<size_t>(i + 1) * raw);
      }
      if (p.segments.empty()) continue;
      const int n = static_cast<int>(p.segments.size());
      p.projection = FeatureProjection::Fit(x, n, raw, c->features);
      p.features = p.projection.Apply(x.data(), n);
      FS_ASSIGN_OR_RETURN(KnnIndex index, KnnIndex::Build(p.features, n, p.projection.dim, c->knn));
      p.knn_blob = index.Serialize();
      p.index = std::make_shared<const KnnIndex>(std::move(index));
      c->partitions.push_back(std::move(p));
    }
  }
  return absl::OkStatus();
}

absl::Status WriteDatabase(const DatabaseContents& contents, const std::string& path) {
  FS_RETURN_IF_ERROR(WithContext(contents.Validate(), path));
  return CommitFileAtomically(path, [&](const std::string& tmp) -> absl::Status {
    FS_ASSIGN_OR_RETURN(auto w, DatabaseStreamWriter::Create(tmp));
    return w->Finish(contents);
  });
}

absl::StatusOr<std::shared_ptr<const Database>> Database::Open(const std::string& path) {
  FS_ASSIGN_OR_RETURN(DatabaseContents c, ReadContents(path));
  FS_RETURN_IF_ERROR(WithContext(c.Validate(), path));
  for (DbPartition& p : c.partitions) {
    auto index = KnnIndex::Deserialize(p.knn_blob, p.features, static_cast<int>(p.segments.size()),
                                       p.projection.dim);
    if (!index.ok()) {
      return WithContext(index.status(), absl::StrCat(path, ": /index/", p.name(), "/knn"));
    }
    p.index = std::make_shared<const KnnIndex>(*std::move(index));
  }
  std::shared_ptr<Database> db(new Database());
  db->path_ = path;
  db->contents_ = std::move(c);
  return std::shared_ptr<const Database>(std::move(db));
}

absl::StatusOr<DatabaseContents> ReadDatabaseTables(const std::string& path,
                                                    StreamedRows* in_file) {
  StreamedRows rows;
  FS_ASSIGN_OR_RETURN(DatabaseContents c, ReadContents(path, /*bulk=*/false, &rows));
  FS_RETURN_IF_ERROR(WithContext(c.Validate(&rows), path));
  if (in_file != nullptr) *in_file = rows;
  return c;
}

struct DatabaseRowReader::Impl {
  std::string path;
  h5::H5Reader r;
  std::vector<std::string> classes;
};

DatabaseRowReader::DatabaseRowReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DatabaseRowReader::~DatabaseRowReader() = default;

absl::StatusOr<std::unique_ptr<DatabaseRowReader>> DatabaseRowReader::Open(
    const std::string& path, const DatabaseContents& tables) {
  FS_ASSIGN_OR_RETURN(h5::H5Reader r, h5::H5Reader::Open(path));
  auto impl = std::make_unique<Impl>(Impl{path, std::move(r), {}});
  for (const DbClass& k : tables.classes) impl->classes.push_back(k.name);
  return std::unique_ptr<DatabaseRowReader>(new DatabaseRowReader(std::move(impl)));
}

absl::Status DatabaseRowReader::Append(int side, int64_t row0, int64_t rows, int64_t variant0,
                                       int64_t variant_rows, DbHand* into) const {
  const h5::H5Reader& r = impl_->r;
  const std::string g = kHandGroups[side];
  auto append = [&](const std::string& name, int64_t first, int64_t n,
                    std::vector<float>* to) -> absl::Status {
    if (n == 0) return absl::OkStatus();
    FS_ASSIGN_OR_RETURN(
        auto a, r.ReadRows<float>(name, static_cast<uint64_t>(first), static_cast<uint64_t>(n)));
    if (!AllFinite(a.data)) {
      return absl::DataLossError(impl_->path + ": " + name + ": non-finite values");
    }
    to->insert(to->end(), a.data.begin(), a.data.end());
    return absl::OkStatus();
  };
  FS_RETURN_IF_ERROR(append(g + "/rotations", row0, rows, &into->rotations));
  FS_RETURN_IF_ERROR(append(g + "/wrist_position", row0, rows, &into->wrist_position));
  FS_RETURN_IF_ERROR(append(g + "/wrist_rotation", row0, rows, &into->wrist_rotation));
  if (r.Exists(g + "/tip_clearance")) {
    FS_RETURN_IF_ERROR(append(g + "/tip_clearance", row0, rows, &into->tip_clearance));
  }
  if (r.Exists(g + "/contact_sensors")) {
    FS_RETURN_IF_ERROR(append(g + "/contact_sensors", row0, rows, &into->contact_sensors));
  }
  if (into->variants.size() != impl_->classes.size()) {
    return absl::InvalidArgumentError(impl_->path + ": " + g +
                                      ": the hand's variant sets do not match the catalog");
  }
  for (size_t k = 0; k < impl_->classes.size(); ++k) {
    const std::string vg = g + "/variants/" + impl_->classes[k];
    DbVariant& v = into->variants[k];
    FS_RETURN_IF_ERROR(append(vg + "/rotations", variant0, variant_rows, &v.rotations));
    FS_RETURN_IF_ERROR(append(vg + "/change", variant0, variant_rows, &v.change));
    FS_RETURN_IF_ERROR(append(vg + "/depth_before", variant0, variant_rows, &v.depth_before));
    FS_RETURN_IF_ERROR(append(vg + "/depth_after", variant0, variant_rows, &v.depth_after));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<const Database>> Database::FromContents(DatabaseContents contents,
                                                                       const std::string& name) {
  FS_RETURN_IF_ERROR(WithContext(contents.Validate(), name));
  for (const DbPartition& p : contents.partitions) {
    if (p.index == nullptr) {
      return absl::InvalidArgumentError(
          absl::StrCat(name, ": partition ", p.name(), " has no index (call BuildPartitions)"));
    }
  }
  std::shared_ptr<Database> db(new Database());
  db->path_ = name;
  db->contents_ = std::move(contents);
  return std::shared_ptr<const Database>(std::move(db));
}

int Database::FindPartition(Side side, SegmentKind kind) const {
  const int hand = side == Side::kLeft ? 0 : 1;
  for (size_t i = 0; i < contents_.partitions.size(); ++i) {
    if (contents_.partitions[i].hand == hand && contents_.partitions[i].kind == kind) {
      return static_cast<int>(i);
    }
  }
  return -1;
}

absl::Status Database::Search(int partition, const float* raw_queries, int n, int dim, int k,
                              DatabaseSearchResult* out) const {
  if (out == nullptr) return absl::InvalidArgumentError("Search: null output");
  if (partition < 0 || partition >= static_cast<int>(contents_.partitions.size())) {
    return absl::InvalidArgumentError(absl::StrCat("Search: no partition ", partition));
  }
  if (dim != raw_dim()) {
    return absl::InvalidArgumentError(absl::StrCat("Search: query dimension ", dim,
                                                   ", the database's features have ", raw_dim()));
  }
  if (n < 0 || n > kMaxQueries) {
    return absl::InvalidArgumentError(
        absl::StrCat("Search: ", n, " queries (0..", kMaxQueries, ")"));
  }
  if (k <= 0 || k > kMaxK) {
    return absl::InvalidArgumentError(absl::StrCat("Search: k = ", k, " (1..", kMaxK, ")"));
  }
  if (n > 0 && raw_queries == nullptr) return absl::InvalidArgumentError("Search: null queries");
  for (int i = 0; i < n; ++i) {
    for (int d = 0; d < dim; ++d) {
      if (!std::isfinite(raw_queries[static_cast<size_t>(i) * dim + d])) {
        return absl::InvalidArgumentError(
            absl::StrCat("Search: query ", i, " value ", d, " is not finite"));
      }
    }
  }
  const DbPartition& p = contents_.partitions[partition];
  const std::vector<float> projected = p.projection.Apply(raw_queries, n);
  std::vector<int64_t> ids;
  FS_RETURN_IF_ERROR(
      p.index->Search(projected.data(), n, p.projection.dim, k, &ids, &out->sq_dists));
  out->segments.resize(ids.size());
  for (size_t i = 0; i < ids.size(); ++i) out->segments[i] = ids[i] < 0 ? -1 : p.segments[ids[i]];
  return absl::OkStatus();
}

HandRig RigOf(const DbHand& hand) {
  return RigOfRecords(hand.side, hand.chain_lengths, hand.rest_offsets, hand.rotations,
                      hand.num_frames());
}

}  // namespace fingersynth
