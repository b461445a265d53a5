#include "core/file_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace fingersynth {
namespace {

std::string ErrnoText() { return std::strerror(errno); }

// A unique, hidden temporary name in the target's folder (so the rename stays on one filesystem).
std::string TempPathFor(const std::string& path) {
  static std::atomic<uint64_t> counter{0};
  const uint64_t clock =
      static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  const uint64_t tag = clock ^ (counter.fetch_add(1) * 0x9E3779B97F4A7C15ull);
  const std::filesystem::path target(path);
  return (target.parent_path() /
          absl::StrCat(".", target.filename().string(), ".tmp-", ::getpid(), "-", tag))
      .string();
}

absl::Status FsyncPath(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), (directory ? O_RDONLY | O_DIRECTORY : O_RDONLY) | O_CLOEXEC);
  if (fd < 0)
    return absl::InternalError(absl::StrCat(path, ": cannot open for fsync: ", ErrnoText()));
  const int rc = ::fsync(fd);
  const std::string err = rc != 0 ? ErrnoText() : "";
  ::close(fd);
  if (rc != 0) return absl::InternalError(absl::StrCat(path, ": fsync failed: ", err));
  return absl::OkStatus();
}

}  // namespace

std::string DirName(const std::string& path) {
  const std::filesystem::path p(path);
  const std::string d = p.parent_path().string();
  return d.empty() ? "." : d;
}

std::string ResolvePath(const std::string& base_dir, const std::string& path) {
  const std::filesystem::path p(path);
  if (p.is_absolute() || base_dir.empty()) return path;
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

absl::StatusOr<std::string> ReadTextFile(const std::string& path, size_t max_bytes) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": is a directory, not a file"));
  }
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", ErrnoText()));
  std::string data;
  char buf[1 << 16];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof buf, f)) > 0) {
    if (data.size() + n > max_bytes) {
      std::fclose(f);
      return absl::ResourceExhaustedError(
          absl::StrCat(path, ": larger than the limit of ", max_bytes, " bytes"));
    }
    data.append(buf, n);
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return absl::DataLossError(absl::StrCat(path, ": read error"));
  return data;
}

absl::Status CommitFileAtomically(const std::string& path,
                                  const std::function<absl::Status(const std::string&)>& write) {
  const std::string dir = DirName(path);
  std::error_code ec;
  if (std::filesystem::path(path).filename().empty()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a file path"));
  }
  if (!std::filesystem::is_directory(dir, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": folder ", dir, " does not exist"));
  }
  const std::string tmp = TempPathFor(path);
  absl::Status s = write(tmp);
  if (s.ok()) s = FsyncPath(tmp, /*directory=*/false);
  if (s.ok() && std::rename(tmp.c_str(), path.c_str()) != 0) {
    s = absl::InternalError(
        absl::StrCat(path, ": cannot rename the temporary file into place: ", ErrnoText()));
  }
  if (!s.ok()) {
    std::filesystem::remove(tmp, ec);
    return s;
  }
  return FsyncPath(dir, /*directory=*/true);
}

absl::Status WriteFileAtomically(const std::string& path, std::string_view contents) {
  return CommitFileAtomically(path, [&](const std::string& tmp) -> absl::Status {
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0)
      return absl::InternalError(
          absl::StrCat(path, ": cannot create a temporary file: ", ErrnoText()));
    size_t done = 0;
    while (done < contents.size()) {
      const ssize_t w = ::write(fd, contents.data() + done, contents.size() - done);
      if (w < 0) {
        if (errno == EINTR) continue;
        const std::string err = ErrnoText();
        ::close(fd);
        return absl::InternalError(absl::StrCat(path, ": write failed: ", err));
      }
      done += static_cast<size_t>(w);
    }
    if (::close(fd) != 0)
      return absl::InternalError(absl::StrCat(path, ": close failed: ", ErrnoText()));
    return absl::OkStatus();
  });
}

}  // namespace fingersynth
