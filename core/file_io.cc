#include "core/file_io.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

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

absl::StatusOr<std::string> FileInFolder(const std::string& folder, const std::string& name,
                                         const std::string& suffix, const std::string& what) {
  if (name.empty() || name == "." || name == ".." ||
      name.find_first_of(std::string_view("/\0", 2)) != std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat(
        what, " \"", absl::CHexEscape(name.substr(0, 200)),
        "\" cannot name an output file: it must be one path component (no '/', not '.' or '..')"));
  }
  return (std::filesystem::path(folder) / (name + suffix)).string();
}

std::string ResolvePath(const std::string& base_dir, const std::string& path) {
  const std::filesystem::path p(path);
  if (p.is_absolute() || base_dir.empty()) return path;
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

namespace {

// What a file mode is, for messages.
const char* KindOf(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISLNK(mode)) return "a symbolic link";
  return "not a regular file";
}

// Temporary files of writes in progress, for the signal handler: fixed slots (no allocation in the
// handler), each a NUL-terminated path or empty.
constexpr int kTempSlots = 16;
constexpr size_t kTempPathMax = 4096;
char g_temp_paths[kTempSlots][kTempPathMax];
std::atomic<bool> g_temp_used[kTempSlots];

int RegisterTemp(const std::string& path) {
  if (path.size() >= kTempPathMax) return -1;
  for (int i = 0; i < kTempSlots; ++i) {
    bool expected = false;
    if (g_temp_used[i].compare_exchange_strong(expected, true)) {
      std::memcpy(g_temp_paths[i], path.c_str(), path.size() + 1);
      return i;
    }
  }
  return -1;
}

void UnregisterTemp(int slot) {
  if (slot < 0) return;
  g_temp_paths[slot][0] = '\0';
  g_temp_used[slot].store(false);
}

void RemoveTempsAndReraise(int sig) {
  for (int i = 0; i < kTempSlots; ++i) {
    if (g_temp_used[i].load() && g_temp_paths[i][0] != '\0') ::unlink(g_temp_paths[i]);
  }
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}

// Temporary files of earlier writes to `path` whose process no longer runs (killed mid-write).
void RemoveStaleTemps(const std::string& path) {
  const std::filesystem::path target(path);
  const std::string prefix = absl::StrCat(".", target.filename().string(), ".tmp-");
  std::error_code ec;
  const std::filesystem::path dir = target.parent_path().empty() ? "." : target.parent_path();
  for (const auto& e : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) != 0) continue;
    const std::string rest = name.substr(prefix.size());
    const size_t dash = rest.find('-');
    if (dash == std::string::npos) continue;
    char* end = nullptr;
    const long pid = std::strtol(rest.c_str(), &end, 10);
    if (end != rest.c_str() + dash || pid <= 0) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // still running
    std::error_code rm;
    std::filesystem::remove(e.path(), rm);
  }
}

}  // namespace

void InstallTempFileCleanup() {
  struct sigaction sa {};
  sa.sa_handler = RemoveTempsAndReraise;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESETHAND;
  ::sigaction(SIGTERM, &sa, nullptr);
  ::sigaction(SIGINT, &sa, nullptr);
}

absl::Status CheckRegularFile(const std::string& path) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open: ", ErrnoText()));
  }
  if (S_ISLNK(st.st_mode) && ::stat(path.c_str(), &st) != 0) {
    return absl::NotFoundError(absl::StrCat(path, ": a dangling symbolic link"));
  }
  if (!S_ISREG(st.st_mode)) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is ", KindOf(st.st_mode), ", not a regular file"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> ReadTextFile(const std::string& path, size_t max_bytes) {
  // O_NONBLOCK: opening a FIFO does not wait for a writer (it is refused just below).
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    return absl::ErrnoToStatus(err, absl::StrCat(path, ": cannot open"));
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    const mode_t mode = st.st_mode;
    ::close(fd);
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is ", KindOf(mode), ", not a regular file"));
  }
  if (static_cast<uint64_t>(st.st_size) > max_bytes) {
    ::close(fd);
    return absl::ResourceExhaustedError(absl::StrCat(
        path, ": ", st.st_size, " bytes, larger than the limit of ", max_bytes, " bytes"));
  }
  std::string data;
  data.reserve(static_cast<size_t>(st.st_size));
  char buf[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n == 0) break;
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN) continue;
      const int err = errno;
      ::close(fd);
      return absl::ErrnoToStatus(err, absl::StrCat(path, ": read error"));
    }
    if (data.size() + static_cast<size_t>(n) > max_bytes) {  // it grew while being read
      ::close(fd);
      return absl::ResourceExhaustedError(
          absl::StrCat(path, ": larger than the limit of ", max_bytes, " bytes"));
    }
    data.append(buf, static_cast<size_t>(n));
  }
  ::close(fd);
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
  // Only a regular file (or nothing) is replaced.
  struct stat st {};
  const char* replace = std::getenv("FINGERSYNTH_REPLACE_SPECIAL");
  if (::lstat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode) &&
      !(replace != nullptr && std::string(replace) == "1" && !S_ISDIR(st.st_mode))) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": is ", KindOf(st.st_mode),
                     "; refusing to replace it with a regular file (choose another path, or set "
                     "FINGERSYNTH_REPLACE_SPECIAL=1)"));
  }
  RemoveStaleTemps(path);
  const std::string tmp = TempPathFor(path);
  const int slot = RegisterTemp(tmp);
  absl::Status s = write(tmp);
  if (s.ok()) s = FsyncPath(tmp, /*directory=*/false);
  if (s.ok() && std::rename(tmp.c_str(), path.c_str()) != 0) {
    s = absl::InternalError(
        absl::StrCat(path, ": cannot rename the temporary file into place: ", ErrnoText()));
  }
  if (!s.ok()) {
    std::filesystem::remove(tmp, ec);
    UnregisterTemp(slot);
    return s;
  }
  UnregisterTemp(slot);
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
