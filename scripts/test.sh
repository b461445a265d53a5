#!/usr/bin/env bash
# Quick start, second command: installs what is missing, builds, and runs the whole test suite (ctest).
# Tests that read ../shared/data fail when it is missing under CI=true and skip elsewhere.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "${JOBS:-$(nproc)}" --timeout 900
# The service's concurrency tests again under ThreadSanitizer, in their own build (build-tsan: the server
# and the integration-test binary only), on the demo database the suite above built. A data race in the
# test client or in the server (which runs instrumented too) fails them. FINGERSYNTH_TSAN=0 skips this.
if [ "${FINGERSYNTH_TSAN:-1}" = 1 ]; then
  BUILD_DIR=build-tsan BUILD_TARGETS="service_server_test fingersynth-server" \
    bash scripts/build.sh -DFINGERSYNTH_SANITIZE=thread -DFINGERSYNTH_BUILD_BENCHMARKS=OFF -DFINGERSYNTH_DCHECK=ON
  SUPP=build-tsan/tsan.supp
  cp tests/service/tsan.supp "$SUPP"
  ldd build-tsan/service/fingersynth-server build-tsan/tests/service_server_test |
    awk '{print $1}' | grep -E '^lib(grpc|gpr|upb|address_sorting|protobuf|absl_|re2|cares|ssl|crypto)' |
    sort -u | sed 's/^/called_from_lib:/' >>"$SUPP"
  TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 suppressions=$PWD/$SUPP" \
  FINGERSYNTH_DEMO_DB="$PWD/$BUILD_DIR/test_out/democap.h5" FINGERSYNTH_DATA_DIR="$PWD/../shared/data" \
    build-tsan/tests/service_server_test \
    --gtest_filter='DemoServer.EightConcurrentClientsGetTheSequentialResults:DemoServer.SynthesisOverRpcIsIdenticalToInProcess:Server.SigtermDuringACallDrainsItAndExitsZero:Server.RoundRobinSpreadsCallsOverTwoReplicas'
fi
# The service suite again with both cores kept busy by a CPU hog (stress-ng, stopping by itself): tests
# that wait on the server wait on readiness signals, so a loaded machine slows them and fails none.
# The two longest (replays of every flag and every clip, no waiting in them) are left out.
# FINGERSYNTH_HOG=0 skips this.
if [ "${FINGERSYNTH_HOG:-1}" = 1 ]; then
  stress-ng --cpu "$(nproc)" --timeout 900s --quiet &
  HOG=$!
  trap 'kill $HOG 2>/dev/null || true' EXIT
  ctest --test-dir "$BUILD_DIR" --output-on-failure -j "${JOBS:-$(nproc)}" --timeout 900 \
    -R '^(Server|DemoServer)\.' -E 'EveryFlagGivesTheSameOutput|EveryBodyAndHandClip'
  kill $HOG 2>/dev/null || true
  wait $HOG 2>/dev/null || true
  trap - EXIT
fi
# The C++ test suite again under AddressSanitizer (leaks included) and UndefinedBehaviorSanitizer,
# built with clang-14 in the fuzz build (build-fuzz: -DFINGERSYNTH_FUZZ=ON instruments every library
# for libFuzzer's coverage as well, so one sanitizer build serves both), then the libFuzzer targets
# for FUZZ_SECONDS each (scripts/fuzz.sh, which also replays fuzz/regressions). Everything the tests
# start (the demo generator and ingest of the demo database, the server, the tools) is the
# instrumented build. Left out, being slow under the sanitizers and their code run by shorter tests
# here: the replays of every flag, clip and protocol (the ManipNet take over RPC among them), the
# golden outputs, the merges, the database builds of Build.* and the generator's (the fuzz seeds run
# both instrumented too); the soak (ASan's quarantine holds freed memory, so its resident-memory
# bounds do not apply); and the tests of Blender, the viewer, Dask and the Python client, which add
# no instrumented code. tests/lsan.supp says which leaks are not ours. FINGERSYNTH_ASAN=0 skips
# this; FUZZ_SECONDS=0 fuzzes nothing (the kept regression inputs still replay).
if [ "${FINGERSYNTH_ASAN:-1}" = 1 ]; then
  ASAN_DIR=build-fuzz
  CC=clang-14 CXX=clang++-14 BUILD_DIR=$ASAN_DIR \
    bash scripts/build.sh -DFINGERSYNTH_FUZZ=ON -DFINGERSYNTH_BUILD_BENCHMARKS=OFF
  ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:allocator_may_return_null=1" \
  UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1" \
  LSAN_OPTIONS="suppressions=$PWD/tests/lsan.supp:print_suppressions=0" \
  ASAN_SYMBOLIZER_PATH=/usr/lib/llvm-14/bin/llvm-symbolizer \
    ctest --test-dir "$ASAN_DIR" --output-on-failure -j "${JOBS:-$(nproc)}" --timeout 900 \
    -E '^(DemoServer\.EveryFlagGivesTheSameOutput|Server\.(EveryBodyAndHandClip|ManipNetTakeOverRpc|PythonClientRoundTrips)|ManipNetProtocol\.(NestedSelection|UnseenClass)|GoldenOutput\.|Merge\.|Soak\.|Build\.|GeneratorTest\.|blender_|viewer_|tools_view_gltf|ingest_dask|clients_python)'
  FUZZ_SECONDS=${FUZZ_SECONDS:-20} BUILD_DIR=$ASAN_DIR bash scripts/fuzz.sh
fi
