// Helpers shared by the fuzz targets (fuzz/README.md): a per-process scratch file for the loaders
// that take a path, and a check that fails loudly.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

namespace fingersynth::fuzz {

// A folder for scratch files: /dev/shm when it exists (no disk traffic), else $TMPDIR, else /tmp.
inline std::string ScratchDir() {
  if (access("/dev/shm", W_OK) == 0) return "/dev/shm";
  const char* tmp = std::getenv("TMPDIR");
  return tmp != nullptr && *tmp != '\0' ? tmp : "/tmp";
}

// "<scratch>/fingersynth_fuzz_<tag>_<pid><suffix>": one per process, so parallel fuzzing jobs
// (-jobs, -fork) do not share it. Removed at exit.
class ScratchFile {
 public:
  ScratchFile(std::string_view tag, std::string_view suffix)
      : path_(ScratchDir() + "/fingersynth_fuzz_" + std::string(tag) + "_" +
              std::to_string(getpid()) + std::string(suffix)) {}
  ~ScratchFile() { unlink(path_.c_str()); }
  ScratchFile(const ScratchFile&) = delete;
  ScratchFile& operator=(const ScratchFile&) = delete;

  const std::string& path() const { return path_; }
  // Replaces the file's contents with the bytes; aborts when it cannot (a broken harness, not a
  // finding of the code under test).
  void Write(const uint8_t* data, size_t size) const {
    const int fd = open(path_.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
    if (fd < 0) Fail("cannot create the scratch file");
    size_t done = 0;
    while (done < size) {
      const ssize_t n = write(fd, data + done, size - done);
      if (n <= 0) Fail("cannot write the scratch file");
      done += static_cast<size_t>(n);
    }
    close(fd);
  }

 private:
  [[noreturn]] void Fail(const char* what) const {
    std::fprintf(stderr, "fuzz harness: %s %s\n", what, path_.c_str());
    std::abort();
  }
  std::string path_;
};

// A property of the code under test that must hold: prints and aborts (a libFuzzer crash).
#define FS_FUZZ_CHECK(cond, ...)                                                          \
  do {                                                                                    \
    if (!(cond)) {                                                                        \
      std::fprintf(stderr, "fuzz check failed: %s (%s:%d): ", #cond, __FILE__, __LINE__); \
      std::fprintf(stderr, __VA_ARGS__);                                                  \
      std::fprintf(stderr, "\n");                                                         \
      std::abort();                                                                       \
    }                                                                                     \
  } while (0)

}  // namespace fingersynth::fuzz
