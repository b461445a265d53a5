// The software's version and build identity, from one place: CMake's project version and the git
// commit the build was configured from (core/version.cc.in, filled in at configure time, which
// scripts/build.sh runs on every build). Every binary's --version prints VersionLine().
#pragma once

#include <string>
#include <string_view>

namespace fingersynth {

// The release version, "MAJOR.MINOR.PATCH" (CMakeLists.txt's project()).
std::string_view Version();
// The source the build came from: `git describe --always --dirty` of the checkout ("0a1b2c3d4e5f",
// "…-dirty" with uncommitted changes), or "unknown" outside a git checkout.
std::string_view SourceId();
// "PROGRAM VERSION (source SOURCE_ID)", e.g. "fingersynth 0.1.0 (source 0a1b2c3d4e5f)".
std::string VersionLine(std::string_view program);

}  // namespace fingersynth
