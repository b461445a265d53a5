// Absolute paths of this build (the checkout, the real data, the tools the tests run), compiled
// into one translation unit only (tests/test_paths.cc, its definitions in tests/CMakeLists.txt). As
// compiler flags of every test file they would differ between checkouts, and ccache (which hashes
// the flags) would compile every test again in each fresh clone CI makes.
#pragma once

namespace fingersynth::testing {

const char* DefaultDataDir();  // FINGERSYNTH_DATA_DIR of the CMake cache (../shared/data)
const char* SourceDir();       // the checkout
const char* ServerBin();       // fingersynth-server
const char* CliBin();          // fingersynth
const char* IngestBin();       // fingersynth-ingest
const char* PythonDir();       // the Python client package built in the build folder

}  // namespace fingersynth::testing

#define FINGERSYNTH_SOURCE_DIR (::fingersynth::testing::SourceDir())
#define FINGERSYNTH_SERVER_BIN (::fingersynth::testing::ServerBin())
#define FINGERSYNTH_CLI_BIN (::fingersynth::testing::CliBin())
#define FINGERSYNTH_INGEST_BIN (::fingersynth::testing::IngestBin())
#define FINGERSYNTH_PYTHON_DIR (::fingersynth::testing::PythonDir())
