#!/usr/bin/env bash
# Quick start, second command: installs what is missing, builds, and runs the whole test suite (ctest).
# Tests that read ../shared/data fail when it is missing under CI=true and skip elsewhere.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
BUILD_DIR=${BUILD_DIR:-build}
ctest --test-dir "$BUILD_DIR" --output-on-failure -j "${JOBS:-$(nproc)}" --timeout 900
