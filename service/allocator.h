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

  absl::Status Validate() const;
  std::string Describe() const;  // for the start-up log line
};

// Applies the options (mallopt). Call before starting threads. Errors name the setting.
absl::Status ConfigureAllocator(const AllocatorOptions& options);

}  // namespace fingersynth::service
