#include "index/h5_file.h"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <map>
#include <mutex>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace fingersynth::h5 {
namespace {

// One lock for every HDF5 call made by this file (see the header).
std::mutex& Hdf5Mutex() {
  static std::mutex m;
  return m;
}

// Takes the lock and turns off HDF5's automatic error printing (per thread in a thread-safe
// build, so it is done on every entry).
class Hdf5Lock {
 public:
  Hdf5Lock() : lock_(Hdf5Mutex()) {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    H5Eclear2(H5E_DEFAULT);
  }

 private:
  std::lock_guard<std::mutex> lock_;
};

herr_t WalkError(unsigned n, const H5E_error2_t* err, void* client) {
  auto* out = static_cast<std::string*>(client);
  if (n >= 8 || out->size() > 2000) return 0;
  char minor[160] = {0};
  H5Eget_msg(err->min_num, nullptr, minor, sizeof(minor));
  absl::StrAppend(out, out->empty() ? "" : "; ", err->func_name ? err->func_name : "?",
                  "(): ", err->desc ? err->desc : "", minor[0] ? " [" : "", minor,
                  minor[0] ? "]" : "");
  return 0;
}

// HDF5's current error stack as text (then cleared).
std::string Hdf5ErrorText() {
  std::string out;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, WalkError, &out);
  H5Eclear2(H5E_DEFAULT);
  return out.empty() ? "no HDF5 error details" : out;
}

std::string Where(const std::string& file, const std::string& object) {
  return object.empty() ? file : absl::StrCat(file, ": ", object);
}

// "file: object: what (HDF5: stack)".
absl::Status Hdf5Error(absl::StatusCode code, const std::string& file, const std::string& object,
                       const std::string& what) {
  return absl::Status(
      code, absl::StrCat(Where(file, object), ": ", what, " (HDF5: ", Hdf5ErrorText(), ")"));
}

// Owns an HDF5 id.
class Hid {
 public:
  Hid() = default;
  Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Hid(Hid&& o) noexcept : id_(std::exchange(o.id_, H5I_INVALID_HID)), close_(o.close_) {}
  Hid& operator=(Hid&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = std::exchange(o.id_, H5I_INVALID_HID);
      close_ = o.close_;
    }
    return *this;
  }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  ~Hid() { Reset(); }
  void Reset() {
    if (id_ >= 0 && close_ != nullptr) close_(id_);
    id_ = H5I_INVALID_HID;
  }
  hid_t get() const { return id_; }
  hid_t Release() { return std::exchange(id_, H5I_INVALID_HID); }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_ = H5I_INVALID_HID;
  herr_t (*close_)(hid_t) = nullptr;
};

std::string Normalize(const std::string& path) {
  if (path.empty()) return "/";
  return path[0] == '/' ? path : "/" + path;
}

// Whether every prefix of `path` is a link that exists (H5Lexists fails on a missing parent).
bool LinkPathExists(hid_t file, const std::string& path) {
  const std::string p = Normalize(path);
  if (p == "/") return true;
  size_t pos = 0;
  while (pos != std::string::npos) {
    pos = p.find('/', pos + 1);
    const std::string prefix = p.substr(0, pos);
    if (prefix.size() > 1 && prefix.back() != '/') {
      const htri_t e = H5Lexists(file, prefix.c_str(), H5P_DEFAULT);
      if (e <= 0) return false;
    }
  }
  return H5Oexists_by_name(file, p.c_str(), H5P_DEFAULT) > 0;
}

template <typename T>
struct TypeInfo;
template <>
struct TypeInfo<float> {
  static hid_t File() { return H5T_IEEE_F32LE; }
  static hid_t Mem() { return H5T_NATIVE_FLOAT; }
  static constexpr H5T_class_t kClass = H5T_FLOAT;
  static constexpr const char* kName = "float32";
};
template <>
struct TypeInfo<double> {
  static hid_t File() { return H5T_IEEE_F64LE; }
  static hid_t Mem() { return H5T_NATIVE_DOUBLE; }
  static constexpr H5T_class_t kClass = H5T_FLOAT;
  static constexpr const char* kName = "float64";
};
template <>
struct TypeInfo<int32_t> {
  static hid_t File() { return H5T_STD_I32LE; }
  static hid_t Mem() { return H5T_NATIVE_INT32; }
  static constexpr H5T_class_t kClass = H5T_INTEGER;
  static constexpr const char* kName = "int32";
};
template <>
struct TypeInfo<int64_t> {
  static hid_t File() { return H5T_STD_I64LE; }
  static hid_t Mem() { return H5T_NATIVE_INT64; }
  static constexpr H5T_class_t kClass = H5T_INTEGER;
  static constexpr const char* kName = "int64";
};
template <>
struct TypeInfo<uint8_t> {
  static hid_t File() { return H5T_STD_U8LE; }
  static hid_t Mem() { return H5T_NATIVE_UINT8; }
  static constexpr H5T_class_t kClass = H5T_INTEGER;
  static constexpr const char* kName = "uint8";
};

std::string ClassName(H5T_class_t c) {
  switch (c) {
    case H5T_INTEGER:
      return "integer";
    case H5T_FLOAT:
      return "float";
    case H5T_STRING:
      return "string";
    case H5T_COMPOUND:
      return "compound";
    case H5T_ARRAY:
      return "array";
    default:
      return absl::StrCat("class ", static_cast<int>(c));
  }
}

// Describes a stored dtype: "float32", "uint16", "string", ...
std::string DescribeType(hid_t type) {
  const H5T_class_t c = H5Tget_class(type);
  const size_t size = H5Tget_size(type);
  if (c == H5T_INTEGER) {
    return absl::StrCat(H5Tget_sign(type) == H5T_SGN_NONE ? "uint" : "int", 8 * size);
  }
  if (c == H5T_FLOAT) return absl::StrCat("float", 8 * size);
  return ClassName(c);
}

std::string DimsText(const std::vector<uint64_t>& dims) {
  std::string s = "[";
  for (size_t i = 0; i < dims.size(); ++i) absl::StrAppend(&s, i ? "," : "", dims[i]);
  return s + "]";
}

// prod(dims) * elem_size, or false on overflow / over `limit`.
bool SizeWithin(const std::vector<uint64_t>& dims, uint64_t elem_size, uint64_t limit,
                uint64_t* bytes) {
  uint64_t n = elem_size;
  for (uint64_t d : dims) {
    if (d != 0 && n > limit / d) return false;
    n *= d;
  }
  *bytes = n;
  return n <= limit;
}

// Chunk dims with at most kMaxChunkBytes: trailing dims are kept whole as far as possible.
std::vector<hsize_t> ChooseChunk(const std::vector<uint64_t>& dims, uint64_t elem_size) {
  std::vector<hsize_t> chunk(dims.begin(), dims.end());
  for (size_t i = 0; i < chunk.size(); ++i) {
    uint64_t rest = elem_size;  // bytes of chunk[i+1..] (already <= dims, so no overflow here
                                // beyond what SizeWithin allowed)
    for (size_t j = i + 1; j < chunk.size(); ++j) rest *= chunk[j];
    if (rest * chunk[i] <= kMaxChunkBytes) break;
    if (rest <= kMaxChunkBytes) {
      chunk[i] = std::max<uint64_t>(1, kMaxChunkBytes / rest);
      break;
    }
    chunk[i] = 1;
  }
  return chunk;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// H5Writer

struct H5Writer::Impl {
  // An open appendable dataset.
  struct Appendable {
    Hid ds;
    size_t elem_size = 0;
    std::vector<hsize_t> dims;  // current extent: {rows, row dims...}
    uint64_t row_elems = 1;     // prod(row dims)
  };
  std::string path;
  Hid file;
  std::map<std::string, Appendable> appendables;
  ~Impl() {
    if (file.ok() || !appendables.empty()) {
      Hdf5Lock lock;
      appendables.clear();
      file.Reset();
      H5Eclear2(H5E_DEFAULT);
    }
  }

  absl::Status CheckOpen(const std::string& object) const {
    if (!file.ok()) {
      return absl::FailedPreconditionError(
          absl::StrCat(Where(path, object), ": the file is already closed"));
    }
    return absl::OkStatus();
  }

  // Writes attribute `name` (replacing it) with `space` / `file_type`, from `mem` in `mem_type`.
  absl::Status WriteAttr(const std::string& object_path, const std::string& name, hid_t file_type,
                         hid_t mem_type, hid_t space, const void* mem) {
    const std::string obj = Normalize(object_path);
    const std::string what = absl::StrCat(obj, " @", name);
    FS_RETURN_IF_ERROR(CheckOpen(what));
    if (name.empty()) return absl::InvalidArgumentError(Where(path, what) + ": empty name");
    if (!LinkPathExists(file.get(), obj)) {
      H5Eclear2(H5E_DEFAULT);
      return absl::NotFoundError(absl::StrCat(Where(path, obj), ": no such object"));
    }
    Hid o(H5Oopen(file.get(), obj.c_str(), H5P_DEFAULT), H5Oclose);
    if (!o.ok()) return Hdf5Error(absl::StatusCode::kInternal, path, obj, "cannot open object");
    const htri_t exists = H5Aexists(o.get(), name.c_str());
    if (exists < 0) return Hdf5Error(absl::StatusCode::kInternal, path, what, "H5Aexists failed");
    if (exists > 0 && H5Adelete(o.get(), name.c_str()) < 0) {
      return Hdf5Error(absl::StatusCode::kInternal, path, what, "cannot replace attribute");
    }
    Hid a(H5Acreate2(o.get(), name.c_str(), file_type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!a.ok())
      return Hdf5Error(absl::StatusCode::kInternal, path, what, "cannot create attribute");
    if (H5Sget_select_npoints(space) > 0 && H5Awrite(a.get(), mem_type, mem) < 0) {
      return Hdf5Error(absl::StatusCode::kInternal, path, what, "cannot write attribute");
    }
    return absl::OkStatus();
  }

  template <typename T>
  absl::Status WriteVectorAttr(const std::string& object_path, const std::string& name,
                               const std::vector<T>& v) {
    // An empty vector is stored with a null dataspace (no elements) and nothing is written.
    const hsize_t n = v.size();
    Hid space(n == 0 ? H5Screate(H5S_NULL) : H5Screate_simple(1, &n, nullptr), H5Sclose);
    if (!space.ok()) {
      return Hdf5Error(absl::StatusCode::kInternal, path, Normalize(object_path) + " @" + name,
                       "cannot create dataspace");
    }
    return WriteAttr(object_path, name, TypeInfo<T>::File(), TypeInfo<T>::Mem(), space.get(),
                     v.data());
  }
};

H5Writer::H5Writer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
H5Writer::H5Writer(H5Writer&&) noexcept = default;
H5Writer& H5Writer::operator=(H5Writer&&) noexcept = default;
H5Writer::~H5Writer() = default;

absl::StatusOr<H5Writer> H5Writer::Create(const std::string& path) {
  Hdf5Lock lock;
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  Hid fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!fapl.ok() || H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_LATEST, H5F_LIBVER_LATEST) < 0 ||
      H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, path, "", "cannot set file access properties");
  }
  impl->file = Hid(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Fclose);
  if (!impl->file.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, path, "", "cannot create HDF5 file");
  }
  return H5Writer(std::move(impl));
}

absl::Status H5Writer::CreateGroup(const std::string& path) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  FS_RETURN_IF_ERROR(impl_->CheckOpen(p));
  Hid g(H5Gcreate2(impl_->file.get(), p.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!g.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, impl_->path, p,
                     "cannot create group (does it exist already, or its parent not?)");
  }
  return absl::OkStatus();
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      const std::string& value) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  const std::string what = Normalize(object_path) + " @" + name;
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  // A fixed-length string type cannot have size 0; an empty string is stored as one NUL byte.
  const std::string stored = value.empty() ? std::string(1, '\0') : value;
  if (!type.ok() || H5Tset_size(type.get(), stored.size()) < 0 ||
      H5Tset_strpad(type.get(), H5T_STR_NULLPAD) < 0 ||
      H5Tset_cset(type.get(), H5T_CSET_UTF8) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, impl_->path, what, "cannot make string type");
  }
  Hid space(H5Screate(H5S_SCALAR), H5Sclose);
  if (!space.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, impl_->path, what, "cannot create dataspace");
  }
  return impl_->WriteAttr(object_path, name, type.get(), type.get(), space.get(), stored.data());
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      const char* value) {
  return WriteAttribute(object_path, name, std::string(value ? value : ""));
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      int value) {
  return WriteAttribute(object_path, name, static_cast<int64_t>(value));
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      int64_t value) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  Hid space(H5Screate(H5S_SCALAR), H5Sclose);
  return impl_->WriteAttr(object_path, name, H5T_STD_I64LE, H5T_NATIVE_INT64, space.get(), &value);
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      double value) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  Hid space(H5Screate(H5S_SCALAR), H5Sclose);
  return impl_->WriteAttr(object_path, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, space.get(),
                          &value);
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      const std::vector<double>& value) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  return impl_->WriteVectorAttr(object_path, name, value);
}

absl::Status H5Writer::WriteAttribute(const std::string& object_path, const std::string& name,
                                      const std::vector<int64_t>& value) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  return impl_->WriteVectorAttr(object_path, name, value);
}

template <typename T>
absl::Status H5Writer::WriteDataset(const std::string& path, const T* data,
                                    const std::vector<uint64_t>& dims,
                                    const DatasetOptions& options) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  const std::string& file = impl_->path;
  FS_RETURN_IF_ERROR(impl_->CheckOpen(p));
  if (dims.empty() || dims.size() > 32) {
    return absl::InvalidArgumentError(
        absl::StrCat(Where(file, p), ": rank must be 1..32, got ", dims.size()));
  }
  if (options.deflate_level < 0 || options.deflate_level > 9) {
    return absl::InvalidArgumentError(
        absl::StrCat(Where(file, p), ": deflate level must be 0..9, got ", options.deflate_level));
  }
  uint64_t bytes = 0;
  if (!SizeWithin(dims, sizeof(T), kMaxDatasetBytes, &bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat(Where(file, p), ": dataset ", DimsText(dims),
                                                     " of ", TypeInfo<T>::kName, " exceeds ",
                                                     kMaxDatasetBytes, " bytes"));
  }
  if (bytes > 0 && data == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(Where(file, p), ": null data"));
  }
  const std::vector<hsize_t> hdims(dims.begin(), dims.end());
  const int rank = static_cast<int>(hdims.size());
  Hid space(H5Screate_simple(rank, hdims.data(), nullptr), H5Sclose);
  Hid dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (!space.ok() || !dcpl.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot create dataspace");
  }
  if (bytes > 0) {
    const std::vector<hsize_t> chunk = ChooseChunk(dims, sizeof(T));
    if (H5Pset_chunk(dcpl.get(), rank, chunk.data()) < 0 ||
        (options.deflate_level > 0 && H5Pset_deflate(dcpl.get(), options.deflate_level) < 0) ||
        H5Pset_fletcher32(dcpl.get()) < 0) {
      return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot set chunking / filters");
    }
  }
  Hid ds(H5Dcreate2(impl_->file.get(), p.c_str(), TypeInfo<T>::File(), space.get(), H5P_DEFAULT,
                    dcpl.get(), H5P_DEFAULT),
         H5Dclose);
  if (!ds.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p,
                     "cannot create dataset (does it exist already, or its parent not?)");
  }
  if (bytes > 0 &&
      H5Dwrite(ds.get(), TypeInfo<T>::Mem(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot write dataset");
  }
  return absl::OkStatus();
}

template <typename T>
absl::Status H5Writer::CreateAppendable(const std::string& path,
                                        const std::vector<uint64_t>& row_dims) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  const std::string& file = impl_->path;
  FS_RETURN_IF_ERROR(impl_->CheckOpen(p));
  if (row_dims.size() > 31) {
    return absl::InvalidArgumentError(
        absl::StrCat(Where(file, p), ": rank must be 1..32, got ", row_dims.size() + 1));
  }
  uint64_t row_bytes = 0;
  if (!SizeWithin(row_dims, sizeof(T), kMaxDatasetBytes, &row_bytes) || row_bytes == 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        Where(file, p), ": row dims ", DimsText(row_dims), " give empty or oversized rows"));
  }
  if (impl_->appendables.count(p)) {
    return absl::InvalidArgumentError(Where(file, p) + ": appendable dataset exists already");
  }
  Impl::Appendable a;
  a.elem_size = sizeof(T);
  a.row_elems = row_bytes / sizeof(T);
  a.dims.push_back(0);
  a.dims.insert(a.dims.end(), row_dims.begin(), row_dims.end());
  std::vector<hsize_t> maxdims = a.dims;
  maxdims[0] = H5S_UNLIMITED;
  std::vector<uint64_t> chunk_request(a.dims.begin(), a.dims.end());
  chunk_request[0] = std::max<uint64_t>(1, kAppendChunkBytes / row_bytes);
  std::vector<hsize_t> chunk = ChooseChunk(chunk_request, sizeof(T));
  const int rank = static_cast<int>(a.dims.size());
  Hid space(H5Screate_simple(rank, a.dims.data(), maxdims.data()), H5Sclose);
  Hid dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (!space.ok() || !dcpl.ok() || H5Pset_chunk(dcpl.get(), rank, chunk.data()) < 0 ||
      H5Pset_fletcher32(dcpl.get()) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot set up an appendable dataset");
  }
  a.ds = Hid(H5Dcreate2(impl_->file.get(), p.c_str(), TypeInfo<T>::File(), space.get(), H5P_DEFAULT,
                        dcpl.get(), H5P_DEFAULT),
             H5Dclose);
  if (!a.ds.ok()) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p,
                     "cannot create dataset (does it exist already, or its parent not?)");
  }
  impl_->appendables.emplace(p, std::move(a));
  return absl::OkStatus();
}

template <typename T>
absl::Status H5Writer::AppendRows(const std::string& path, const T* data, uint64_t rows) {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  const std::string& file = impl_->path;
  FS_RETURN_IF_ERROR(impl_->CheckOpen(p));
  auto it = impl_->appendables.find(p);
  if (it == impl_->appendables.end()) {
    return absl::NotFoundError(Where(file, p) + ": no appendable dataset (CreateAppendable first)");
  }
  Impl::Appendable& a = it->second;
  if (a.elem_size != sizeof(T)) {
    return absl::InvalidArgumentError(
        absl::StrCat(Where(file, p), ": appending ", TypeInfo<T>::kName, " to another dtype"));
  }
  if (rows == 0) return absl::OkStatus();
  if (data == nullptr) return absl::InvalidArgumentError(Where(file, p) + ": null data");
  std::vector<uint64_t> grown(a.dims.begin(), a.dims.end());
  grown[0] += rows;
  uint64_t bytes = 0;
  if (grown[0] < rows || !SizeWithin(grown, sizeof(T), kMaxDatasetBytes, &bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat(Where(file, p), ": dataset ", DimsText(grown),
                                                     " of ", TypeInfo<T>::kName, " exceeds ",
                                                     kMaxDatasetBytes, " bytes"));
  }
  std::vector<hsize_t> extent(grown.begin(), grown.end());
  if (H5Dset_extent(a.ds.get(), extent.data()) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot extend dataset");
  }
  Hid fspace(H5Dget_space(a.ds.get()), H5Sclose);
  std::vector<hsize_t> start(extent.size(), 0), count = extent;
  start[0] = a.dims[0];
  count[0] = rows;
  Hid mspace(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
  if (!fspace.ok() || !mspace.ok() ||
      H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                          nullptr) < 0 ||
      H5Dwrite(a.ds.get(), TypeInfo<T>::Mem(), mspace.get(), fspace.get(), H5P_DEFAULT, data) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot append rows");
  }
  a.dims[0] = extent[0];
  return absl::OkStatus();
}

absl::Status H5Writer::Close() {
  if (!impl_) return absl::FailedPreconditionError("H5Writer: moved-from object");
  Hdf5Lock lock;
  FS_RETURN_IF_ERROR(impl_->CheckOpen(""));
  absl::Status s;
  impl_->appendables.clear();
  if (H5Fflush(impl_->file.get(), H5F_SCOPE_GLOBAL) < 0) {
    s = Hdf5Error(absl::StatusCode::kInternal, impl_->path, "", "flush failed");
  }
  const hid_t id = impl_->file.Release();
  if (H5Fclose(id) < 0 && s.ok()) {
    s = Hdf5Error(absl::StatusCode::kInternal, impl_->path, "", "close failed");
  }
  return s;
}

// ---------------------------------------------------------------------------------------------
// H5Reader

struct H5Reader::Impl {
  std::string path;
  Hid file;
  ~Impl() {
    if (file.ok()) {
      Hdf5Lock lock;
      file.Reset();
      H5Eclear2(H5E_DEFAULT);
    }
  }

  // Opens attribute `name` on `object_path`.
  absl::StatusOr<Hid> OpenAttr(const std::string& object_path, const std::string& name) const {
    const std::string obj = Normalize(object_path);
    const std::string what = obj + " @" + name;
    if (!LinkPathExists(file.get(), obj)) {
      H5Eclear2(H5E_DEFAULT);
      return absl::NotFoundError(absl::StrCat(Where(path, obj), ": no such object"));
    }
    Hid o(H5Oopen(file.get(), obj.c_str(), H5P_DEFAULT), H5Oclose);
    if (!o.ok()) return Hdf5Error(absl::StatusCode::kDataLoss, path, obj, "cannot open object");
    const htri_t exists = H5Aexists(o.get(), name.c_str());
    if (exists < 0) {
      return Hdf5Error(absl::StatusCode::kDataLoss, path, what, "cannot read attributes");
    }
    if (exists == 0) return absl::NotFoundError(Where(path, what) + ": no such attribute");
    Hid a(H5Aopen(o.get(), name.c_str(), H5P_DEFAULT), H5Aclose);
    if (!a.ok()) return Hdf5Error(absl::StatusCode::kDataLoss, path, what, "cannot open attribute");
    return a;
  }

  // Checks the attribute's class and returns its element count; `vector` = 1-D (or scalar).
  absl::StatusOr<uint64_t> AttrShape(hid_t attr, const std::string& what, H5T_class_t want,
                                     bool vector) const {
    Hid type(H5Aget_type(attr), H5Tclose);
    Hid space(H5Aget_space(attr), H5Sclose);
    if (!type.ok() || !space.ok()) {
      return Hdf5Error(absl::StatusCode::kDataLoss, path, what, "cannot read attribute type");
    }
    const H5T_class_t c = H5Tget_class(type.get());
    if (c != want) {
      H5Eclear2(H5E_DEFAULT);
      return absl::InvalidArgumentError(absl::StrCat(Where(path, what), ": attribute is ",
                                                     DescribeType(type.get()), ", expected ",
                                                     ClassName(want)));
    }
    const int rank = H5Sget_simple_extent_ndims(space.get());
    const hssize_t n = H5Sget_simple_extent_npoints(space.get());
    if (rank < 0 || n < 0) {
      return Hdf5Error(absl::StatusCode::kDataLoss, path, what, "cannot read attribute shape");
    }
    if (vector ? rank > 1 : n != 1) {
      return absl::InvalidArgumentError(absl::StrCat(Where(path, what), ": attribute has rank ",
                                                     rank, " and ", n, " elements, expected ",
                                                     vector ? "a 1-D array" : "a scalar"));
    }
    return static_cast<uint64_t>(n);
  }

  template <typename T>
  absl::StatusOr<std::vector<T>> ReadNumericAttr(const std::string& object_path,
                                                 const std::string& name, bool vector) const {
    const std::string what = Normalize(object_path) + " @" + name;
    FS_ASSIGN_OR_RETURN(Hid a, OpenAttr(object_path, name));
    FS_ASSIGN_OR_RETURN(const uint64_t n, AttrShape(a.get(), what, TypeInfo<T>::kClass, vector));
    if (n > kMaxAttributeBytes / sizeof(T)) {
      return absl::ResourceExhaustedError(Where(path, what) + ": attribute too large");
    }
    std::vector<T> out(n);
    if (n > 0 && H5Aread(a.get(), TypeInfo<T>::Mem(), out.data()) < 0) {
      return Hdf5Error(absl::StatusCode::kDataLoss, path, what,
                       "cannot read attribute (or the value does not fit)");
    }
    return out;
  }
};

H5Reader::H5Reader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
H5Reader::H5Reader(H5Reader&&) noexcept = default;
H5Reader& H5Reader::operator=(H5Reader&&) noexcept = default;
H5Reader::~H5Reader() = default;

absl::StatusOr<H5Reader> H5Reader::Open(const std::string& path) {
  // Opened first by hand (outside the HDF5 lock) to tell "missing" and "not a file HDF5 can seek
  // in" from "not HDF5".
  // Without blocking: a FIFO is refused at once instead of holding the caller until a writer
  // comes.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", std::strerror(errno)));
  }
  struct stat st {};
  const bool regular = fstat(fd, &st) == 0 && S_ISREG(st.st_mode);
  ::close(fd);
  if (!regular) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a regular file (an HDF5 file must be seekable)"));
  }
  Hdf5Lock lock;
  auto impl = std::make_unique<Impl>();
  impl->path = path;
  Hid fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (!fapl.ok() || H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, path, "", "cannot set file access properties");
  }
  impl->file = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
  if (!impl->file.ok()) {
    return Hdf5Error(absl::StatusCode::kDataLoss, path, "",
                     "cannot open as HDF5 (not an HDF5 file, truncated or corrupted)");
  }
  return H5Reader(std::move(impl));
}

bool H5Reader::Exists(const std::string& path) const {
  if (!impl_ || !impl_->file.ok()) return false;
  Hdf5Lock lock;
  const bool e = LinkPathExists(impl_->file.get(), path);
  H5Eclear2(H5E_DEFAULT);
  return e;
}

namespace {
herr_t CollectName(hid_t, const char* name, const H5L_info_t*, void* client) {
  static_cast<std::vector<std::string>*>(client)->emplace_back(name);
  return 0;
}
}  // namespace

absl::StatusOr<std::vector<std::string>> H5Reader::ListGroup(const std::string& path) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  if (!LinkPathExists(impl_->file.get(), p)) {
    H5Eclear2(H5E_DEFAULT);
    return absl::NotFoundError(absl::StrCat(Where(impl_->path, p), ": no such group"));
  }
  Hid g(H5Gopen2(impl_->file.get(), p.c_str(), H5P_DEFAULT), H5Gclose);
  if (!g.ok()) return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot open group");
  std::vector<std::string> names;
  hsize_t idx = 0;
  if (H5Literate(g.get(), H5_INDEX_NAME, H5_ITER_INC, &idx, CollectName, &names) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot list group");
  }
  return names;
}

namespace {
struct AttrCollector {
  std::vector<std::pair<std::string, std::string>> out;
};
herr_t CollectAttr(hid_t loc, const char* name, const H5A_info_t*, void* client) {
  auto* c = static_cast<AttrCollector*>(client);
  hid_t a = H5Aopen(loc, name, H5P_DEFAULT);
  if (a < 0) return -1;
  hid_t type = H5Aget_type(a);
  hid_t space = H5Aget_space(a);
  std::string t = type < 0 ? std::string("?") : DescribeType(type);
  if (type >= 0 && H5Tget_class(type) == H5T_STRING) t = "string";
  if (space >= 0 && H5Sget_simple_extent_ndims(space) == 1) t += "[]";
  if (type >= 0) H5Tclose(type);
  if (space >= 0) H5Sclose(space);
  H5Aclose(a);
  c->out.emplace_back(name, t);
  return 0;
}
}  // namespace

absl::StatusOr<ObjectInfo> H5Reader::Describe(const std::string& path) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  const std::string p = Normalize(path);
  if (!LinkPathExists(impl_->file.get(), p)) {
    H5Eclear2(H5E_DEFAULT);
    return absl::NotFoundError(absl::StrCat(Where(impl_->path, p), ": no such object"));
  }
  Hid o(H5Oopen(impl_->file.get(), p.c_str(), H5P_DEFAULT), H5Oclose);
  if (!o.ok()) return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot open object");
  ObjectInfo info;
  const H5I_type_t kind = H5Iget_type(o.get());
  info.is_group = kind == H5I_GROUP;
  if (kind == H5I_DATASET) {
    Hid type(H5Dget_type(o.get()), H5Tclose);
    Hid space(H5Dget_space(o.get()), H5Sclose);
    if (!type.ok() || !space.ok()) {
      return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot read type / shape");
    }
    info.dtype = DescribeType(type.get());
    const int rank = H5Sget_simple_extent_ndims(space.get());
    if (rank < 0) return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot read rank");
    std::vector<hsize_t> dims(static_cast<size_t>(rank));
    if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
    info.dims.assign(dims.begin(), dims.end());
  }
  AttrCollector collector;
  hsize_t idx = 0;
  if (H5Aiterate2(o.get(), H5_INDEX_NAME, H5_ITER_INC, &idx, CollectAttr, &collector) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, impl_->path, p, "cannot list attributes");
  }
  info.attributes = std::move(collector.out);
  return info;
}

absl::StatusOr<std::string> H5Reader::ReadAttributeString(const std::string& object_path,
                                                          const std::string& name) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  const std::string& file = impl_->path;
  const std::string what = Normalize(object_path) + " @" + name;
  FS_ASSIGN_OR_RETURN(Hid a, impl_->OpenAttr(object_path, name));
  FS_RETURN_IF_ERROR(impl_->AttrShape(a.get(), what, H5T_STRING, /*vector=*/false).status());
  Hid type(H5Aget_type(a.get()), H5Tclose);
  if (!type.ok()) return Hdf5Error(absl::StatusCode::kDataLoss, file, what, "cannot read type");
  const htri_t vlen = H5Tis_variable_str(type.get());
  if (vlen < 0) return Hdf5Error(absl::StatusCode::kDataLoss, file, what, "cannot read type");
  if (vlen > 0) {  // written by other tools (h5py's default)
    Hid mem(H5Tcopy(H5T_C_S1), H5Tclose);
    if (!mem.ok() || H5Tset_size(mem.get(), H5T_VARIABLE) < 0 ||
        H5Tset_cset(mem.get(), H5Tget_cset(type.get())) < 0) {
      return Hdf5Error(absl::StatusCode::kInternal, file, what, "cannot make string type");
    }
    char* s = nullptr;
    if (H5Aread(a.get(), mem.get(), &s) < 0) {
      return Hdf5Error(absl::StatusCode::kDataLoss, file, what, "cannot read attribute");
    }
    std::string out = s ? s : "";
    H5free_memory(s);
    return out;
  }
  const size_t size = H5Tget_size(type.get());
  if (size == 0 || size > kMaxAttributeBytes) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, what, "bad string size");
  }
  std::string out(size, '\0');
  if (H5Aread(a.get(), type.get(), out.data()) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, what, "cannot read attribute");
  }
  // NULLPAD / NULLTERM: the value ends at the first NUL; SPACEPAD: trailing spaces are padding.
  if (const size_t nul = out.find('\0'); nul != std::string::npos) out.resize(nul);
  if (H5Tget_strpad(type.get()) == H5T_STR_SPACEPAD) {
    while (!out.empty() && out.back() == ' ') out.pop_back();
  }
  return out;
}

absl::StatusOr<int64_t> H5Reader::ReadAttributeInt64(const std::string& object_path,
                                                     const std::string& name) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  FS_ASSIGN_OR_RETURN(auto v, impl_->ReadNumericAttr<int64_t>(object_path, name, false));
  return v.at(0);
}

absl::StatusOr<double> H5Reader::ReadAttributeDouble(const std::string& object_path,
                                                     const std::string& name) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  FS_ASSIGN_OR_RETURN(auto v, impl_->ReadNumericAttr<double>(object_path, name, false));
  return v.at(0);
}

absl::StatusOr<std::vector<double>> H5Reader::ReadAttributeDoubles(const std::string& object_path,
                                                                   const std::string& name) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  return impl_->ReadNumericAttr<double>(object_path, name, true);
}

absl::StatusOr<std::vector<int64_t>> H5Reader::ReadAttributeInt64s(const std::string& object_path,
                                                                   const std::string& name) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  return impl_->ReadNumericAttr<int64_t>(object_path, name, true);
}

namespace {
// Opens dataset `p` of `file` for reading as T: checks the dtype; fills dims.
template <typename T>
absl::StatusOr<Hid> OpenForRead(hid_t fid, const std::string& file, const std::string& p,
                                std::vector<uint64_t>* dims) {
  if (!LinkPathExists(fid, p)) {
    H5Eclear2(H5E_DEFAULT);
    return absl::NotFoundError(absl::StrCat(Where(file, p), ": no such dataset"));
  }
  Hid ds(H5Dopen2(fid, p.c_str(), H5P_DEFAULT), H5Dclose);
  if (!ds.ok()) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, p, "cannot open dataset (is it a group?)");
  }
  Hid type(H5Dget_type(ds.get()), H5Tclose);
  Hid space(H5Dget_space(ds.get()), H5Sclose);
  if (!type.ok() || !space.ok()) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, p, "cannot read dataset type / shape");
  }
  const H5T_class_t c = H5Tget_class(type.get());
  const size_t size = H5Tget_size(type.get());
  const bool want_signed = std::is_signed_v<T> || std::is_floating_point_v<T>;
  const bool is_signed = c != H5T_INTEGER || H5Tget_sign(type.get()) != H5T_SGN_NONE;
  if (c != TypeInfo<T>::kClass || size != sizeof(T) || is_signed != want_signed) {
    H5Eclear2(H5E_DEFAULT);
    return absl::InvalidArgumentError(absl::StrCat(Where(file, p), ": dataset dtype is ",
                                                   DescribeType(type.get()), ", expected ",
                                                   TypeInfo<T>::kName));
  }
  const int rank = H5Sget_simple_extent_ndims(space.get());
  if (rank < 0) return Hdf5Error(absl::StatusCode::kDataLoss, file, p, "cannot read rank");
  std::vector<hsize_t> hdims(static_cast<size_t>(rank));
  if (rank > 0 && H5Sget_simple_extent_dims(space.get(), hdims.data(), nullptr) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, p, "cannot read dims");
  }
  dims->assign(hdims.begin(), hdims.end());
  return ds;
}
}  // namespace

template <typename T>
absl::StatusOr<Array<T>> H5Reader::ReadDataset(const std::string& path,
                                               const ExpectedShape& expected) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  const std::string& file = impl_->path;
  const std::string p = Normalize(path);
  Array<T> out;
  FS_ASSIGN_OR_RETURN(Hid ds, OpenForRead<T>(impl_->file.get(), file, p, &out.dims));
  const int rank = static_cast<int>(out.dims.size());
  const int want_rank =
      expected.dims.empty() ? expected.rank : static_cast<int>(expected.dims.size());
  if (want_rank >= 0 && rank != want_rank) {
    return absl::InvalidArgumentError(absl::StrCat(Where(file, p), ": dataset has rank ", rank, " ",
                                                   DimsText(out.dims), ", expected rank ",
                                                   want_rank));
  }
  for (size_t i = 0; i < expected.dims.size(); ++i) {
    if (expected.dims[i] != kAnyDim && static_cast<uint64_t>(expected.dims[i]) != out.dims[i]) {
      std::string want = "[";
      for (size_t j = 0; j < expected.dims.size(); ++j) {
        absl::StrAppend(
            &want, j ? "," : "",
            expected.dims[j] == kAnyDim ? std::string("*") : absl::StrCat(expected.dims[j]));
      }
      return absl::InvalidArgumentError(absl::StrCat(Where(file, p), ": dataset dims ",
                                                     DimsText(out.dims), ", expected ", want, "]"));
    }
  }
  uint64_t bytes = 0;
  if (!SizeWithin(out.dims, sizeof(T), kMaxDatasetBytes, &bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat(
        Where(file, p), ": dataset ", DimsText(out.dims), " exceeds ", kMaxDatasetBytes, " bytes"));
  }
  out.data.resize(bytes / sizeof(T));
  if (bytes > 0 &&
      H5Dread(ds.get(), TypeInfo<T>::Mem(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data.data()) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, p,
                     "cannot read dataset (corrupted or truncated? checksum failure?)");
  }
  return out;
}

template <typename T>
absl::StatusOr<Array<T>> H5Reader::ReadRows(const std::string& path, uint64_t row0,
                                            uint64_t rows) const {
  if (!impl_) return absl::FailedPreconditionError("H5Reader: moved-from object");
  Hdf5Lock lock;
  const std::string& file = impl_->path;
  const std::string p = Normalize(path);
  std::vector<uint64_t> stored;
  FS_ASSIGN_OR_RETURN(Hid ds, OpenForRead<T>(impl_->file.get(), file, p, &stored));
  if (stored.empty()) return absl::InvalidArgumentError(Where(file, p) + ": a scalar dataset");
  if (row0 > stored[0] || rows > stored[0] - row0) {
    return absl::OutOfRangeError(absl::StrCat(Where(file, p), ": rows [", row0, ", ", row0 + rows,
                                              ") outside the ", stored[0], " stored"));
  }
  Array<T> out;
  out.dims = stored;
  out.dims[0] = rows;
  uint64_t bytes = 0;
  if (!SizeWithin(out.dims, sizeof(T), kMaxDatasetBytes, &bytes)) {
    return absl::ResourceExhaustedError(absl::StrCat(Where(file, p), ": rows ", DimsText(out.dims),
                                                     " exceed ", kMaxDatasetBytes, " bytes"));
  }
  out.data.resize(bytes / sizeof(T));
  if (bytes == 0) return out;
  std::vector<hsize_t> start(stored.size(), 0), count(out.dims.begin(), out.dims.end());
  start[0] = row0;
  Hid fspace(H5Dget_space(ds.get()), H5Sclose);
  Hid mspace(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
  if (!fspace.ok() || !mspace.ok() ||
      H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(),
                          nullptr) < 0) {
    return Hdf5Error(absl::StatusCode::kInternal, file, p, "cannot select rows");
  }
  if (H5Dread(ds.get(), TypeInfo<T>::Mem(), mspace.get(), fspace.get(), H5P_DEFAULT,
              out.data.data()) < 0) {
    return Hdf5Error(absl::StatusCode::kDataLoss, file, p,
                     "cannot read rows (corrupted or truncated? checksum failure?)");
  }
  return out;
}

#define FS_H5_INSTANTIATE(T)                                                                      \
  template absl::Status H5Writer::WriteDataset<T>(                                                \
      const std::string&, const T*, const std::vector<uint64_t>&, const DatasetOptions&);         \
  template absl::StatusOr<Array<T>> H5Reader::ReadDataset<T>(const std::string&,                  \
                                                             const ExpectedShape&) const;         \
  template absl::Status H5Writer::CreateAppendable<T>(const std::string&,                         \
                                                      const std::vector<uint64_t>&);              \
  template absl::Status H5Writer::AppendRows<T>(const std::string&, const T*, uint64_t);          \
  template absl::StatusOr<Array<T>> H5Reader::ReadRows<T>(const std::string&, uint64_t, uint64_t) \
      const;
FS_H5_INSTANTIATE(float)
FS_H5_INSTANTIATE(double)
FS_H5_INSTANTIATE(int32_t)
FS_H5_INSTANTIATE(int64_t)
FS_H5_INSTANTIATE(uint8_t)
#undef FS_H5_INSTANTIATE

}  // namespace fingersynth::h5
