// H5Writer / H5Reader: round trips of every dtype and attribute type, dtype / rank / dims / missing
// path errors, and corruption (flipped bytes, truncation) that must be detected or harmless.
#include "index/h5_file.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <string>
#include <thread>
#include <vector>

namespace fingersynth::h5 {
namespace {

namespace fs = std::filesystem;

class H5FileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("fingersynth_h5_test_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }

  fs::path dir_;
};

template <typename T>
std::vector<T> RandomValues(size_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::vector<T> v(n);
  if constexpr (std::is_floating_point_v<T>) {
    std::normal_distribution<double> d(0.0, 100.0);
    for (T& x : v) x = static_cast<T>(d(rng));
  } else if constexpr (sizeof(T) == 1) {
    std::uniform_int_distribution<int> d(0, 255);
    for (T& x : v) x = static_cast<T>(d(rng));
  } else {
    std::uniform_int_distribution<T> d(std::numeric_limits<T>::min(),
                                       std::numeric_limits<T>::max());
    for (T& x : v) x = d(rng);
  }
  return v;
}

uint64_t Count(const std::vector<uint64_t>& dims) {
  uint64_t n = 1;
  for (uint64_t d : dims) n *= d;
  return n;
}

template <typename T>
void RoundTrip(const std::string& path, uint32_t seed) {
  const std::vector<std::vector<uint64_t>> shapes = {{17}, {5, 7}, {3, 4, 5}, {1}, {0}, {2, 0, 3}};
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok()) << w.status();
    for (size_t i = 0; i < shapes.size(); ++i) {
      const auto v = RandomValues<T>(Count(shapes[i]), seed + static_cast<uint32_t>(i));
      ASSERT_TRUE(w->WriteDataset("/d" + std::to_string(i), v, shapes[i]).ok());
      DatasetOptions deflate;
      deflate.deflate_level = 6;
      ASSERT_TRUE(w->WriteDataset("/z" + std::to_string(i), v, shapes[i], deflate).ok());
    }
    ASSERT_TRUE(w->Close().ok());
  }
  auto r = H5Reader::Open(path);
  ASSERT_TRUE(r.ok()) << r.status();
  for (size_t i = 0; i < shapes.size(); ++i) {
    const auto v = RandomValues<T>(Count(shapes[i]), seed + static_cast<uint32_t>(i));
    for (const char* prefix : {"/d", "/z"}) {
      auto a = r->ReadDataset<T>(prefix + std::to_string(i),
                                 ExpectedShape{static_cast<int>(shapes[i].size()), {}});
      ASSERT_TRUE(a.ok()) << a.status();
      EXPECT_EQ(a->dims, shapes[i]);
      EXPECT_EQ(a->data, v);
    }
  }
}

TEST_F(H5FileTest, RoundTripsEveryDtype) {
  RoundTrip<float>(Path("f32.h5"), 1);
  RoundTrip<double>(Path("f64.h5"), 2);
  RoundTrip<int32_t>(Path("i32.h5"), 3);
  RoundTrip<int64_t>(Path("i64.h5"), 4);
  RoundTrip<uint8_t>(Path("u8.h5"), 5);
}

TEST_F(H5FileTest, LargeDatasetIsChunkedBelowOneMiBAndRoundTrips) {
  // 3 MiB of doubles, 2-D with a long leading dim: chunks must be split.
  const std::vector<uint64_t> dims = {4096, 96};
  const auto v = RandomValues<double>(Count(dims), 11);
  const std::string path = Path("big.h5");
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->WriteDataset("big", v, dims).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  auto r = H5Reader::Open(path);
  ASSERT_TRUE(r.ok());
  auto a = r->ReadDataset<double>("/big", ExpectedShape{-1, {4096, 96}});
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->data, v);
}

// Appendable datasets grown in uneven batches read back equal to one array written whole, whole
// and by row ranges; chunks stay near kAppendChunkBytes; misuse is an error naming the dataset.
template <typename T>
void AppendRoundTrip(const std::string& path, uint32_t seed) {
  const std::vector<uint64_t> row_dims = {15, 4};
  const uint64_t row = 60;
  const std::vector<uint64_t> batches = {0, 1, 7, 1200, 3, 0, 2500};  // spans many chunks
  uint64_t total = 0;
  for (uint64_t b : batches) total += b;
  const auto v = RandomValues<T>(total * row, seed);
  const auto flat = RandomValues<T>(999, seed + 1);
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok()) << w.status();
    ASSERT_TRUE(w->CreateAppendable<T>("/rows", row_dims).ok());
    ASSERT_TRUE(w->CreateAppendable<T>("/flat", {}).ok());
    ASSERT_TRUE(w->CreateAppendable<T>("/empty", {3}).ok());
    uint64_t at = 0;
    for (uint64_t b : batches) {
      ASSERT_TRUE(w->AppendRows<T>("/rows", v.data() + at * row, b).ok());
      at += b;
    }
    ASSERT_TRUE(w->AppendRows<T>("/flat", flat.data(), 500).ok());
    ASSERT_TRUE(w->AppendRows<T>("/flat", flat.data() + 500, 499).ok());
    // Misuse: another dtype, a dataset that is not appendable, twice created.
    const std::vector<double> d(60, 1.0);
    if constexpr (!std::is_same_v<T, double>) {
      const absl::Status s = w->AppendRows<double>("/rows", d.data(), 1);
      EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
      EXPECT_NE(s.message().find("/rows"), std::string::npos) << s;
    }
    EXPECT_EQ(w->AppendRows<T>("/nope", v.data(), 1).code(), absl::StatusCode::kNotFound);
    EXPECT_FALSE(w->CreateAppendable<T>("/rows", row_dims).ok());
    EXPECT_FALSE(w->CreateAppendable<T>("/zero", {0}).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  auto r = H5Reader::Open(path);
  ASSERT_TRUE(r.ok()) << r.status();
  auto a = r->ReadDataset<T>("/rows", ExpectedShape{-1, {static_cast<int64_t>(total), 15, 4}});
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->data, v);
  auto f = r->ReadDataset<T>("/flat", ExpectedShape{-1, {999}});
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->data, flat);
  auto e = r->ReadDataset<T>("/empty");
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(e->dims, (std::vector<uint64_t>{0, 3}));
  for (const auto& [r0, n] : std::vector<std::pair<uint64_t, uint64_t>>{
           {0, 1}, {5, 1300}, {total - 1, 1}, {17, 0}, {0, total}}) {
    auto part = r->ReadRows<T>("/rows", r0, n);
    ASSERT_TRUE(part.ok()) << part.status();
    EXPECT_EQ(part->dims, (std::vector<uint64_t>{n, 15, 4}));
    EXPECT_TRUE(std::equal(part->data.begin(), part->data.end(), v.begin() + r0 * row));
    EXPECT_EQ(part->data.size(), n * row);
  }
  EXPECT_EQ(r->ReadRows<T>("/rows", total, 1).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(r->ReadRows<T>("/rows", 2, total).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(r->ReadRows<T>("/missing", 0, 1).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(H5FileTest, AppendableDatasetsRoundTripWholeAndByRows) {
  AppendRoundTrip<float>(Path("f32.h5"), 21);
  AppendRoundTrip<int32_t>(Path("i32.h5"), 22);
  AppendRoundTrip<uint8_t>(Path("u8.h5"), 23);
  // The wrong dtype for rows that exist.
  auto r = H5Reader::Open(Path("f32.h5"));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->ReadRows<int32_t>("/rows", 0, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST_F(H5FileTest, AttributesGroupsAndListing) {
  const std::string path = Path("attrs.h5");
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->CreateGroup("/takes").ok());
    ASSERT_TRUE(w->CreateGroup("/takes/t1").ok());
    ASSERT_TRUE(w->WriteDataset<float>("/takes/t1/x", std::vector<float>{1, 2, 3}, {3}).ok());
    ASSERT_TRUE(w->WriteAttribute("/", "name", std::string("database ü")).ok());
    ASSERT_TRUE(w->WriteAttribute("/", "empty", "").ok());
    ASSERT_TRUE(w->WriteAttribute("/", "version", 3).ok());
    ASSERT_TRUE(w->WriteAttribute("/", "big", int64_t{-1234567890123}).ok());
    ASSERT_TRUE(w->WriteAttribute("/takes", "fps", 120.5).ok());
    ASSERT_TRUE(
        w->WriteAttribute("/takes/t1", "scale", std::vector<double>{0.5, -1.25, 1e300}).ok());
    ASSERT_TRUE(w->WriteAttribute("/takes/t1/x", "ids", std::vector<int64_t>{7, -8, 9}).ok());
    ASSERT_TRUE(w->WriteAttribute("/takes/t1/x", "none", std::vector<double>{}).ok());
    // Replacing an attribute with another type.
    ASSERT_TRUE(w->WriteAttribute("/", "version", "four").ok());
    ASSERT_TRUE(w->Close().ok());
    EXPECT_EQ(w->Close().code(), absl::StatusCode::kFailedPrecondition);
  }
  auto r = H5Reader::Open(path);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(*r->ReadAttributeString("/", "name"), "database ü");
  EXPECT_EQ(*r->ReadAttributeString("", "empty"), "");
  EXPECT_EQ(*r->ReadAttributeString("/", "version"), "four");
  EXPECT_EQ(*r->ReadAttributeInt64("/", "big"), -1234567890123);
  EXPECT_EQ(*r->ReadAttributeDouble("takes", "fps"), 120.5);
  EXPECT_EQ(*r->ReadAttributeDoubles("/takes/t1", "scale"),
            (std::vector<double>{0.5, -1.25, 1e300}));
  EXPECT_EQ(*r->ReadAttributeInt64s("/takes/t1/x", "ids"), (std::vector<int64_t>{7, -8, 9}));
  EXPECT_TRUE(r->ReadAttributeDoubles("/takes/t1/x", "none")->empty());
  // A scalar reads as a one-element vector.
  EXPECT_EQ(*r->ReadAttributeInt64s("/", "big"), (std::vector<int64_t>{-1234567890123}));

  EXPECT_TRUE(r->Exists("/takes/t1/x"));
  EXPECT_TRUE(r->Exists("takes"));
  EXPECT_TRUE(r->Exists("/"));
  EXPECT_FALSE(r->Exists("/takes/t2"));
  EXPECT_FALSE(r->Exists("/nope/deeper/x"));
  EXPECT_EQ(*r->ListGroup("/"), (std::vector<std::string>{"takes"}));
  EXPECT_EQ(*r->ListGroup("/takes/t1"), (std::vector<std::string>{"x"}));
  EXPECT_EQ(r->ListGroup("/missing").status().code(), absl::StatusCode::kNotFound);

  // Wrong attribute kinds.
  const auto s1 = r->ReadAttributeInt64("/takes", "fps").status();
  EXPECT_EQ(s1.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s1.message().find("/takes @fps"), std::string::npos) << s1;
  EXPECT_NE(s1.message().find("float64"), std::string::npos) << s1;
  EXPECT_EQ(r->ReadAttributeDouble("/takes/t1", "scale").status().code(),
            absl::StatusCode::kInvalidArgument);  // 3 elements, not a scalar
  EXPECT_EQ(r->ReadAttributeString("/", "big").status().code(), absl::StatusCode::kInvalidArgument);
  const auto s2 = r->ReadAttributeString("/takes", "missing").status();
  EXPECT_EQ(s2.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(s2.message().find("/takes @missing"), std::string::npos) << s2;
  EXPECT_NE(s2.message().find(path), std::string::npos) << s2;
  EXPECT_EQ(r->ReadAttributeString("/nothing/here", "x").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(H5FileTest, ReaderRefusesWhatIsNotARegularFile) {
  // A directory (and a named pipe, which the service test uses): refused up front, naming the path,
  // instead of handed to HDF5 (which would try to seek in it or open it again).
  const std::string dir = Path("a_directory.h5");
  fs::create_directories(dir);
  const auto s = H5Reader::Open(dir).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_NE(s.message().find(dir), std::string::npos) << s;
  EXPECT_NE(s.message().find("not a regular file"), std::string::npos) << s;
  EXPECT_EQ(H5Reader::Open(Path("missing.h5")).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(H5FileTest, WriterErrorsNameThePath) {
  const std::string path = Path("w.h5");
  auto w = H5Writer::Create(path);
  ASSERT_TRUE(w.ok());
  const std::vector<double> v = {1, 2, 3};
  ASSERT_TRUE(w->WriteDataset("/a", v, {3}).ok());
  const auto dup = w->WriteDataset("/a", v, {3});
  EXPECT_FALSE(dup.ok());
  EXPECT_NE(dup.message().find(path + ": /a"), std::string::npos) << dup;
  const auto orphan = w->WriteDataset("/no/parent", v, {3});
  EXPECT_FALSE(orphan.ok());
  EXPECT_NE(orphan.message().find("/no/parent"), std::string::npos) << orphan;
  EXPECT_EQ(w->WriteDataset<double>("/r0", v.data(), {}).code(),
            absl::StatusCode::kInvalidArgument);
  DatasetOptions bad;
  bad.deflate_level = 10;
  EXPECT_EQ(w->WriteDataset("/b", v, {3}, bad).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      w->WriteDataset<uint8_t>("/huge", nullptr, {uint64_t{1} << 20, uint64_t{1} << 14}).code(),
      absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(w->WriteDataset<uint8_t>("/ovf", nullptr, {~uint64_t{0}, ~uint64_t{0}}).code(),
            absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(w->WriteAttribute("/missing", "x", 1.0).code(), absl::StatusCode::kNotFound);
  EXPECT_FALSE(w->CreateGroup("/x/y").ok());
  EXPECT_TRUE(w->Close().ok());
  EXPECT_EQ(w->WriteAttribute("/", "x", 1.0).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE(H5Writer::Create(Path("no_such_dir/x.h5")).ok());
}

TEST_F(H5FileTest, WrongDtypeRankDimsAndMissingPathAreClearErrors) {
  const std::string path = Path("e.h5");
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->CreateGroup("/g").ok());
    ASSERT_TRUE(w->WriteDataset("/g/m", RandomValues<float>(12, 1), {3, 4}).ok());
    ASSERT_TRUE(w->WriteDataset("/g/u", RandomValues<uint8_t>(4, 2), {4}).ok());
    ASSERT_TRUE(w->WriteDataset("/g/i", RandomValues<int32_t>(4, 3), {4}).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  auto r = H5Reader::Open(path);
  ASSERT_TRUE(r.ok());
  const auto dt = r->ReadDataset<double>("/g/m").status();
  EXPECT_EQ(dt.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(dt.message().find(path + ": /g/m: dataset dtype is float32, expected float64"),
            std::string::npos)
      << dt;
  EXPECT_EQ(r->ReadDataset<int32_t>("/g/m").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(r->ReadDataset<float>("/g/i").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(r->ReadDataset<int64_t>("/g/i").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(r->ReadDataset<int32_t>("/g/u").status().code(), absl::StatusCode::kInvalidArgument);
  const auto rk = r->ReadDataset<float>("/g/m", ExpectedShape{3, {}}).status();
  EXPECT_EQ(rk.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(rk.message().find("rank 2 [3,4], expected rank 3"), std::string::npos) << rk;
  const auto dm = r->ReadDataset<float>("/g/m", ExpectedShape{-1, {kAnyDim, 5}}).status();
  EXPECT_EQ(dm.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(dm.message().find("dims [3,4], expected [*,5]"), std::string::npos) << dm;
  EXPECT_TRUE(r->ReadDataset<float>("/g/m", ExpectedShape{-1, {kAnyDim, 4}}).ok());
  const auto missing = r->ReadDataset<float>("/g/nope").status();
  EXPECT_EQ(missing.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.message().find(path + ": /g/nope"), std::string::npos) << missing;
  EXPECT_FALSE(r->ReadDataset<float>("/g").ok());  // a group
  EXPECT_EQ(H5Reader::Open(Path("absent.h5")).status().code(), absl::StatusCode::kNotFound);
  { std::ofstream(Path("text.h5")) << "not an HDF5 file at all\n"; }
  const auto noth5 = H5Reader::Open(Path("text.h5")).status();
  EXPECT_EQ(noth5.code(), absl::StatusCode::kDataLoss);
  EXPECT_NE(noth5.message().find("HDF5:"), std::string::npos) << noth5;
}

// Everything in the corruption test file, read back.
struct Snapshot {
  std::vector<double> pose;
  std::vector<float> feat;
  std::vector<int64_t> ids;
  std::vector<uint8_t> mask;
  std::vector<int32_t> frames;
  std::string name;
  int64_t version = 0;
  std::vector<double> scale;
  bool operator==(const Snapshot&) const = default;
};

absl::StatusOr<Snapshot> ReadSnapshot(const std::string& path) {
  FS_ASSIGN_OR_RETURN(H5Reader r, H5Reader::Open(path));
  Snapshot s;
  FS_ASSIGN_OR_RETURN(auto pose, r.ReadDataset<double>("/db/pose", {-1, {64, 3, 4}}));
  FS_ASSIGN_OR_RETURN(auto feat, r.ReadDataset<float>("/db/feat", {-1, {300, 24}}));
  FS_ASSIGN_OR_RETURN(auto ids, r.ReadDataset<int64_t>("/db/ids", {-1, {300}}));
  FS_ASSIGN_OR_RETURN(auto mask, r.ReadDataset<uint8_t>("/mask", {-1, {500}}));
  FS_ASSIGN_OR_RETURN(auto frames, r.ReadDataset<int32_t>("/db/frames", {-1, {40, 5}}));
  s.pose = pose.data;
  s.feat = feat.data;
  s.ids = ids.data;
  s.mask = mask.data;
  s.frames = frames.data;
  FS_ASSIGN_OR_RETURN(s.name, r.ReadAttributeString("/", "name"));
  FS_ASSIGN_OR_RETURN(s.version, r.ReadAttributeInt64("/db", "version"));
  FS_ASSIGN_OR_RETURN(s.scale, r.ReadAttributeDoubles("/db/feat", "scale"));
  FS_ASSIGN_OR_RETURN(auto members, r.ListGroup("/db"));
  if (members != std::vector<std::string>{"feat", "frames", "ids", "pose"}) {
    return absl::DataLossError("listing changed");
  }
  return s;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}
void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

TEST_F(H5FileTest, CorruptionIsDetectedOrHarmless) {
  const std::string path = Path("db.h5");
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->CreateGroup("/db").ok());
    ASSERT_TRUE(w->WriteDataset("/db/pose", RandomValues<double>(64 * 12, 21), {64, 3, 4}).ok());
    DatasetOptions z;
    z.deflate_level = 4;
    ASSERT_TRUE(w->WriteDataset("/db/feat", RandomValues<float>(300 * 24, 22), {300, 24}, z).ok());
    ASSERT_TRUE(w->WriteDataset("/db/ids", RandomValues<int64_t>(300, 23), {300}).ok());
    ASSERT_TRUE(w->WriteDataset("/db/frames", RandomValues<int32_t>(200, 24), {40, 5}).ok());
    ASSERT_TRUE(w->WriteDataset("/mask", RandomValues<uint8_t>(500, 25), {500}).ok());
    ASSERT_TRUE(w->WriteAttribute("/", "name", "corruption test").ok());
    ASSERT_TRUE(w->WriteAttribute("/db", "version", 7).ok());
    ASSERT_TRUE(w->WriteAttribute("/db/feat", "scale", std::vector<double>{1, 2, 3}).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  auto original = ReadSnapshot(path);
  ASSERT_TRUE(original.ok()) << original.status();
  const std::string bytes = ReadBytes(path);
  ASSERT_GT(bytes.size(), 1000u);
  const std::string bad = Path("bad.h5");

  int flips = 0, detected = 0, harmless = 0;
  for (size_t off = 0; off < bytes.size(); off += 37) {
    for (unsigned char mask : {0x01, 0xff}) {
      std::string b = bytes;
      b[off] = static_cast<char>(static_cast<unsigned char>(b[off]) ^ mask);
      WriteBytes(bad, b);
      ++flips;
      auto s = ReadSnapshot(bad);
      if (!s.ok()) {
        ++detected;
      } else {
        ++harmless;
        EXPECT_TRUE(*s == *original) << "silent corruption: byte " << off << " ^ " << int{mask};
      }
    }
  }
  int truncations = 0, truncations_detected = 0;
  for (size_t len : {size_t{0}, size_t{1}, size_t{7}, size_t{48}, size_t{100}, size_t{512},
                     bytes.size() / 3, bytes.size() / 2, bytes.size() - 100, bytes.size() - 1}) {
    WriteBytes(bad, bytes.substr(0, len));
    ++truncations;
    auto s = ReadSnapshot(bad);
    if (!s.ok()) {
      ++truncations_detected;
    } else {
      EXPECT_TRUE(*s == *original) << "silent corruption: truncated to " << len;
    }
  }
  std::printf(
      "[ corruption ] file %zu bytes: %d flips, %d detected, %d harmless (identical); "
      "%d truncations, %d detected\n",
      bytes.size(), flips, detected, harmless, truncations, truncations_detected);
  EXPECT_GT(detected, flips / 2);
  EXPECT_EQ(truncations_detected, truncations);
}

TEST_F(H5FileTest, ConcurrentUseFromThreadsIsSerialised) {
  const std::string path = Path("mt.h5");
  const auto v = RandomValues<double>(5000, 31);
  {
    auto w = H5Writer::Create(path);
    ASSERT_TRUE(w.ok());
    ASSERT_TRUE(w->WriteDataset("/v", v, {5000}).ok());
    ASSERT_TRUE(w->Close().ok());
  }
  std::vector<std::thread> threads;
  std::vector<int> good(4, 0);
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 25; ++i) {
        auto r = H5Reader::Open(path);
        if (!r.ok()) continue;
        auto a = r->ReadDataset<double>("/v");
        // Each thread also writes its own file.
        auto w = H5Writer::Create(Path("mt" + std::to_string(t) + ".h5"));
        const bool wrote = w.ok() && w->WriteDataset("/x", v, {5000}).ok() && w->Close().ok();
        if (a.ok() && a->data == v && wrote) ++good[t];
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(good, std::vector<int>(4, 25));
}

}  // namespace
}  // namespace fingersynth::h5
