// Debug invariant checks for hot loops that index raw arrays after their inputs were validated.
//
// FS_DCHECK(condition) aborts with file, line and the condition when it is false, in builds
// without NDEBUG or with FINGERSYNTH_ENABLE_DCHECK defined (CMake option FINGERSYNTH_DCHECK);
// otherwise it compiles to nothing (the condition is not evaluated). It guards invariants the code
// itself establishes — never input validation, which returns a Status.
#pragma once

#include <cstdio>
#include <cstdlib>

#if !defined(NDEBUG) || defined(FINGERSYNTH_ENABLE_DCHECK)
#define FS_DCHECK(condition)                                                                   \
  do {                                                                                         \
    if (!(condition)) {                                                                        \
      std::fprintf(stderr, "%s:%d: invariant violated: %s\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                            \
    }                                                                                          \
  } while (false)
#else
#define FS_DCHECK(condition) \
  do {                       \
  } while (false && (condition))
#endif
