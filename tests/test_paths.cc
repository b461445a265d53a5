#include "tests/test_paths.h"

namespace fingersynth::testing {

const char* DefaultDataDir() { return FS_TEST_DATA_DIR; }
const char* SourceDir() { return FS_TEST_SOURCE_DIR; }
const char* ServerBin() { return FS_TEST_SERVER_BIN; }
const char* CliBin() { return FS_TEST_CLI_BIN; }
const char* IngestBin() { return FS_TEST_INGEST_BIN; }
const char* PythonDir() { return FS_TEST_PYTHON_DIR; }

}  // namespace fingersynth::testing
