// The exit codes of every fingersynth binary (docs/cli.md), for scripts and pipelines:
//   0 success (also --help and --version);
//   1 the work failed: bad input (the message names the file, line or field), a refusal by the
//     server, a failed write;
//   2 usage: an unknown or missing flag, a value out of range, a bad option combination;
//   3 a server that cannot be reached or did not answer in time (health, info, query, remote
//     synthesize): worth retrying, unlike 1.
#pragma once

#include <cstdio>
#include <new>
#include <stdexcept>

namespace fingersynth {

inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitUnreachable = 3;

// CLI11's App::exit(error) returns its own codes (0 for --help / --version, 100+ for the kinds of
// parse error): every parse error becomes kExitUsage.
inline int UsageExit(int cli11_code) { return cli11_code == 0 ? kExitOk : kExitUsage; }

// Runs a tool's `body` (returning its exit code). An allocation that fails (std::bad_alloc, or
// std::length_error for a size beyond the library's limits: an input past every documented limit)
// ends with "TOOL: out of memory" and kExitFailure instead of an abort.
template <class Body>
int ExitCodeOf(const char* tool, Body&& body) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: out of memory\n", tool);
  } catch (const std::length_error& e) {
    std::fprintf(stderr, "%s: too large: %s\n", tool, e.what());
  }
  return kExitFailure;
}

}  // namespace fingersynth
