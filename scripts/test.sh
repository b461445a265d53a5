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
