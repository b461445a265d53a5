// The server's memory allocator settings (glibc malloc), applied at start-up before any thread.
//
// Why: a synthesis call allocates and frees tens of megabytes (the request and response messages,
// the engine's per-frame buffers). With glibc's defaults, allocations above a (dynamic) threshold
// are fresh mmap()s and freed memory above 128 KiB at the top of a heap goes back to the kernel, so
// every call pays ~10 000 page faults for memory the previous call just returned, and each gRPC
// handler thread starts its own empty arena. Measured on the RPC benchmark (docs/performance.md,
// "Service"): the engine ran ~10 % slower inside the server than in process; with these defaults
// it runs alike.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/status.h"

namespace fingersynth::service {

struct AllocatorOptions {
  // malloc arenas shared by all threads (0 = glibc's default, 8 per core). Fewer arenas keep freed
  // memory warm for whichever handler thread takes the next call, at the price of lock contention
  // between concurrent calls (small next to a call's work).
  int arenas = 1;
  // Freed memory the process keeps for the next call instead of returning it to the kernel (MiB,
  // M_TRIM_THRESHOLD); 0 = glibc's default (dynamic, from 128 KiB).
  int retain_mib = 1024;
  // Allocations below this size come from the arenas, above it from fresh mmap()s (MiB,
  // M_MMAP_THRESHOLD; glibc's maximum is 32); 0 = glibc's default (dynamic, from 128 KiB).
  int mmap_threshold_mib = 32;
  // Once no call has been in flight for this long after the last one ended, the memory the process
  // keeps (retain_mib, and free pages inside the arenas) goes back to the kernel (malloc_trim), so
  // that a burst of large requests does not leave the server holding its peak (seconds; 0 = never).
  // Back-to-back calls keep their warm memory.
  double idle_release_s = 2.0;
  // While idle, released again when malloc's free memory has grown by this much since the last
  // release (MiB): what connections closing after the calls free (checked every 100 ms).
  int idle_release_growth_mib = 8;

  absl::Status Validate() const;
  std::string Describe() const;  // for the start-up log line
};

// Applies the options (mallopt). Call before starting threads. Errors name the setting.
absl::Status ConfigureAllocator(const AllocatorOptions& options);

// Returns the free memory of every arena to the kernel (malloc_trim(0)); the resident set size
// before and after (bytes, from /proc/self/statm; 0 when it cannot be read).
struct ReleasedMemory {
  int64_t rss_before = 0, rss_after = 0;
  // After the release: bytes malloc has handed out and not got back, and bytes it holds free
  // (mallinfo2: uordblks + hblkhd, fordblks).
  int64_t malloc_in_use = 0, malloc_free = 0;
};
ReleasedMemory ReleaseFreeMemory();

// Bytes malloc holds free (mallinfo2's fordblks; a release does not lower it: the pages of free
// chunks go back to the kernel, the chunks stay malloc's).
int64_t MallocFreeBytes();

// Resident set size of this process (bytes; 0 when /proc/self/statm cannot be read).
int64_t ResidentBytes();

}  // namespace fingersynth::service
