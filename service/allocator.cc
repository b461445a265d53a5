#include "service/allocator.h"

#include <malloc.h>
#include <unistd.h>

#include <cstdio>

#include "absl/strings/str_cat.h"

namespace fingersynth::service {

namespace {
// Under AddressSanitizer its allocator replaces glibc's and mallopt() only answers 0: the settings
// are still validated, and otherwise have nothing to tune (the sanitizer build of the tests).
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kGlibcAllocator = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kGlibcAllocator = false;
#else
constexpr bool kGlibcAllocator = true;
#endif
#else
constexpr bool kGlibcAllocator = true;
#endif
constexpr int kMaxRetainMib = 2047;       // mallopt takes an int number of bytes
constexpr int kMaxMmapThresholdMib = 32;  // glibc's HEAP_MAX_SIZE / 2 on 64-bit machines
}  // namespace

absl::Status AllocatorOptions::Validate() const {
  if (arenas < 0 || arenas > 1024) {
    return absl::InvalidArgumentError(
        absl::StrCat("malloc arenas must be in [0, 1024], got ", arenas));
  }
  if (retain_mib < 0 || retain_mib > kMaxRetainMib) {
    return absl::InvalidArgumentError(
        absl::StrCat("retained memory must be in [0, ", kMaxRetainMib, "] MiB, got ", retain_mib));
  }
  if (mmap_threshold_mib < 0 || mmap_threshold_mib > kMaxMmapThresholdMib) {
    return absl::InvalidArgumentError(absl::StrCat(
        "mmap threshold must be in [0, ", kMaxMmapThresholdMib, "] MiB, got ", mmap_threshold_mib));
  }
  if (!(idle_release_s >= 0 && idle_release_s <= 86400)) {
    return absl::InvalidArgumentError(
        absl::StrCat("idle release must be in [0, 86400] s, got ", idle_release_s));
  }
  if (idle_release_growth_mib < 1 || idle_release_growth_mib > 1 << 20) {
    return absl::InvalidArgumentError(absl::StrCat(
        "idle release growth must be in [1, 1048576] MiB, got ", idle_release_growth_mib));
  }
  return absl::OkStatus();
}

std::string AllocatorOptions::Describe() const {
  auto value = [](int v, const char* unit) {
    return v == 0 ? std::string("glibc default") : absl::StrCat(v, unit);
  };
  return absl::StrCat("malloc arenas ", value(arenas, ""), ", retain ", value(retain_mib, " MiB"),
                      ", mmap above ", value(mmap_threshold_mib, " MiB"), ", release after ",
                      idle_release_s > 0 ? absl::StrCat(idle_release_s, " s idle") : "never");
}

absl::Status ConfigureAllocator(const AllocatorOptions& options) {
  if (absl::Status s = options.Validate(); !s.ok()) return s;
  if (!kGlibcAllocator) return absl::OkStatus();
  if (options.arenas > 0 && mallopt(M_ARENA_MAX, options.arenas) != 1) {
    return absl::InternalError(absl::StrCat("mallopt(M_ARENA_MAX, ", options.arenas, ") refused"));
  }
  if (options.retain_mib > 0 && mallopt(M_TRIM_THRESHOLD, options.retain_mib << 20) != 1) {
    return absl::InternalError(
        absl::StrCat("mallopt(M_TRIM_THRESHOLD, ", options.retain_mib, " MiB) refused"));
  }
  if (options.mmap_threshold_mib > 0 &&
      mallopt(M_MMAP_THRESHOLD, options.mmap_threshold_mib << 20) != 1) {
    return absl::InternalError(
        absl::StrCat("mallopt(M_MMAP_THRESHOLD, ", options.mmap_threshold_mib, " MiB) refused"));
  }
  return absl::OkStatus();
}

int64_t ResidentBytes() {
  std::FILE* f = std::fopen("/proc/self/statm", "r");
  if (f == nullptr) return 0;
  long long size = 0, resident = 0;
  const bool ok = std::fscanf(f, "%lld %lld", &size, &resident) == 2;
  std::fclose(f);
  return ok ? static_cast<int64_t>(resident) * sysconf(_SC_PAGESIZE) : 0;
}

int64_t MallocFreeBytes() { return static_cast<int64_t>(mallinfo2().fordblks); }

ReleasedMemory ReleaseFreeMemory() {
  ReleasedMemory r;
  r.rss_before = ResidentBytes();
  malloc_trim(0);
  r.rss_after = ResidentBytes();
  const struct mallinfo2 info = mallinfo2();
  r.malloc_in_use = static_cast<int64_t>(info.uordblks + info.hblkhd);
  r.malloc_free = static_cast<int64_t>(info.fordblks);
  return r;
}

}  // namespace fingersynth::service
