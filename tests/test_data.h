// Access to the real data in ../shared/data for tests.
//
// FS_REQUIRE_DATA(path) skips the test with a message when the file is missing, except under
// CI=true, where missing data is a failure: CI always has ../shared beside the checkout.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "tests/test_paths.h"

namespace fingersynth::testing {

inline std::string DataDir() {
  if (const char* env = std::getenv("FINGERSYNTH_DATA_DIR"); env && *env) return env;
  return DefaultDataDir();
}
inline std::string DataPath(const std::string& rel) { return DataDir() + "/" + rel; }
inline std::string SourcePath(const std::string& rel) {
  return std::string(FINGERSYNTH_SOURCE_DIR) + "/" + rel;
}
inline bool InCi() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}

}  // namespace fingersynth::testing

#define FS_REQUIRE_DATA(rel)                                                             \
  do {                                                                                   \
    const std::string fs_p_ = ::fingersynth::testing::DataPath(rel);                     \
    if (!std::filesystem::exists(fs_p_)) {                                               \
      if (::fingersynth::testing::InCi()) FAIL() << "real test data missing: " << fs_p_; \
      GTEST_SKIP() << "real test data missing (set FINGERSYNTH_DATA_DIR): " << fs_p_;    \
    }                                                                                    \
  } while (false)
