// A small wrapper over the HDF5 C API for the database file.
//
// H5Writer creates a file in the latest HDF5 format (H5Pset_libver_bounds(LATEST, LATEST)), so all
// file metadata (superblock, object headers, chunk indices) carries checksums, and writes every
// non-empty dataset chunked with the Fletcher32 filter (optionally deflated). H5Reader opens such a
// file read-only and checks what it reads: the dtype class, size and sign against T, the rank and
// (optionally) the dims against the caller's expectation, and the size against kMaxDatasetBytes
// before anything is allocated. A flipped byte or a truncated file therefore gives an error, not
// wrong numbers (tests/index/h5_file_test.cc flips bytes and truncates to check this).
//
// Errors: every HDF5 failure becomes an absl::Status whose message names the file and the object
// path and carries HDF5's error stack (HDF5's own printing to stderr is turned off). Codes:
// NotFound for a missing file, object or attribute; InvalidArgument for bad arguments or a dtype,
// rank or dims mismatch; ResourceExhausted for a dataset over kMaxDatasetBytes; DataLoss when HDF5
// fails to read an existing file or object (corruption, truncation, failed checksum); Internal when
// HDF5 fails while writing.
//
// Thread-safety: HDF5 keeps global state, so every call into HDF5 made by this wrapper (including
// destructors) holds one process-wide mutex. Calls are thus serialised, and H5Writer / H5Reader
// objects may be used from any thread, but not one object from two threads at once. Code elsewhere
// in the process must not call HDF5 directly while these objects are in use.
//
// Atomicity: H5Writer::Create writes (and truncates) the named file in place. For a crash-safe
// database file, write through CommitFileAtomically (core/file_io.h):
//   CommitFileAtomically(path, [&](const std::string& tmp) -> absl::Status {
//     FS_ASSIGN_OR_RETURN(auto w, h5::H5Writer::Create(tmp)); ...; return w.Close(); });
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/status.h"

namespace fingersynth::h5 {

// Largest dataset (in bytes of its in-memory element type) that is written or read: 8 GiB.
inline constexpr uint64_t kMaxDatasetBytes = uint64_t{8} << 30;
// Upper bound on the automatically chosen chunk size.
inline constexpr uint64_t kMaxChunkBytes = uint64_t{1} << 20;
// Chunk size of an appendable dataset (H5Writer::CreateAppendable): its final size is unknown when
// it is created and HDF5 allocates whole chunks, so it is smaller than kMaxChunkBytes (a nearly
// empty appendable dataset costs at most this much).
inline constexpr uint64_t kAppendChunkBytes = uint64_t{64} << 10;
// Largest attribute value that is read (strings and arrays): 64 MiB.
inline constexpr uint64_t kMaxAttributeBytes = uint64_t{64} << 20;

struct DatasetOptions {
  // 0 = no compression; 1..9 = deflate (zlib) level. Fletcher32 is always on.
  int deflate_level = 0;
};

// Expected shape for H5Reader::ReadDataset. rank -1 = any; non-empty dims fix the rank and each
// entry (kAnyDim = any).
inline constexpr int64_t kAnyDim = -1;
struct ExpectedShape {
  int rank = -1;
  std::vector<int64_t> dims;
};

// A dataset read back: row-major data, dims outermost first.
template <typename T>
struct Array {
  std::vector<T> data;
  std::vector<uint64_t> dims;
};

class H5Writer {
 public:
  // Creates (truncating) `path`.
  static absl::StatusOr<H5Writer> Create(const std::string& path);

  H5Writer(H5Writer&&) noexcept;
  H5Writer& operator=(H5Writer&&) noexcept;
  ~H5Writer();  // closes the file if Close() was not called, ignoring errors

  // Creates a group; parents must exist ("/a" before "/a/b"). Paths are absolute or relative to
  // the root.
  absl::Status CreateGroup(const std::string& path);

  // Writes (replacing) an attribute on an existing group or dataset ("/" is the root group).
  // Strings are stored fixed-length UTF-8; integers as int64 LE; reals as float64 LE; vectors as
  // 1-D attributes.
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              const std::string& value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              const char* value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              int64_t value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name, int value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              double value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              const std::vector<double>& value);
  absl::Status WriteAttribute(const std::string& object_path, const std::string& name,
                              const std::vector<int64_t>& value);

  // Writes a new dataset of prod(dims) elements (row-major) at `path`; the parent group must
  // exist. T is float, double, int32_t, int64_t or uint8_t. Rank 1..32; a dataset with a zero
  // dim is stored unchunked (it has no data).
  template <typename T>
  absl::Status WriteDataset(const std::string& path, const T* data,
                            const std::vector<uint64_t>& dims, const DatasetOptions& options = {});
  template <typename T>
  absl::Status WriteDataset(const std::string& path, const std::vector<T>& data,
                            const std::vector<uint64_t>& dims, const DatasetOptions& options = {}) {
    return WriteDataset<T>(path, data.data(), dims, options);
  }

  // An appendable dataset: created empty (first dim 0, unlimited), grown by AppendRows. A row is
  // prod(row_dims) elements (row_dims may be empty: a 1-D dataset). Chunked to about
  // kAppendChunkBytes, Fletcher32 on; it stays open until Close. The total stays within
  // kMaxDatasetBytes (ResourceExhausted naming the dataset).
  template <typename T>
  absl::Status CreateAppendable(const std::string& path, const std::vector<uint64_t>& row_dims);
  // Appends `rows` rows (rows × prod(row_dims) elements, row-major) to an appendable dataset of the
  // same T. rows 0 is a no-op.
  template <typename T>
  absl::Status AppendRows(const std::string& path, const T* data, uint64_t rows);
  template <typename T>
  absl::Status AppendRows(const std::string& path, const std::vector<T>& data, uint64_t rows) {
    return AppendRows<T>(path, data.data(), rows);
  }

  // Flushes and closes the file; reports errors. Further calls fail with FailedPrecondition.
  absl::Status Close();

 private:
  struct Impl;
  explicit H5Writer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// What an object is, for layout checks and inspection tools.
struct ObjectInfo {
  bool is_group = false;
  std::string dtype;           // datasets: "float32", "int64", "uint8", ...; groups: ""
  std::vector<uint64_t> dims;  // datasets
  // Attribute name → type: "string", "int64", "float64", or "int64[]" / "float64[]" for 1-D.
  std::vector<std::pair<std::string, std::string>> attributes;  // sorted by name
};

class H5Reader {
 public:
  // Opens `path` read-only.
  static absl::StatusOr<H5Reader> Open(const std::string& path);

  H5Reader(H5Reader&&) noexcept;
  H5Reader& operator=(H5Reader&&) noexcept;
  ~H5Reader();

  // Whether an object (group or dataset) exists at `path`; false on any error.
  bool Exists(const std::string& path) const;
  // Names of the members of a group, sorted by name.
  absl::StatusOr<std::vector<std::string>> ListGroup(const std::string& path) const;

  // Describes the group or dataset at `path`.
  absl::StatusOr<ObjectInfo> Describe(const std::string& path) const;

  // Attribute readers check the stored class (string / integer / float) and element count (1 for
  // scalars; 1-D for vectors). Integer reads fail if the stored value does not fit int64.
  absl::StatusOr<std::string> ReadAttributeString(const std::string& object_path,
                                                  const std::string& name) const;
  absl::StatusOr<int64_t> ReadAttributeInt64(const std::string& object_path,
                                             const std::string& name) const;
  absl::StatusOr<double> ReadAttributeDouble(const std::string& object_path,
                                             const std::string& name) const;
  absl::StatusOr<std::vector<double>> ReadAttributeDoubles(const std::string& object_path,
                                                           const std::string& name) const;
  absl::StatusOr<std::vector<int64_t>> ReadAttributeInt64s(const std::string& object_path,
                                                           const std::string& name) const;

  // Reads a whole dataset. The stored dtype must have T's class (float / integer), size and
  // signedness; the shape must match `expected`; the size must be <= kMaxDatasetBytes.
  template <typename T>
  absl::StatusOr<Array<T>> ReadDataset(const std::string& path,
                                       const ExpectedShape& expected = {}) const;
  // Reads rows [row0, row0 + rows) of a dataset of rank >= 1 (dims [rows, the stored dims after the
  // first]); the same dtype checks. A range outside the stored rows is OutOfRange.
  template <typename T>
  absl::StatusOr<Array<T>> ReadRows(const std::string& path, uint64_t row0, uint64_t rows) const;

 private:
  struct Impl;
  explicit H5Reader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace fingersynth::h5
