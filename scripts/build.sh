#!/usr/bin/env bash
# Configures and builds fingersynth with CMake + Ninja + ccache.
#   BUILD_DIR (default build), BUILD_TYPE (default RelWithDebInfo), JOBS (default: nproc),
#   BUILD_TARGETS (default: all), extra CMake arguments are passed through.
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
BUILD_TYPE=${BUILD_TYPE:-RelWithDebInfo}
JOBS=${JOBS:-$(nproc)}
export CCACHE_DIR=${CCACHE_DIR:-$HOME/.cache/ccache}
export CCACHE_MAXSIZE=${CCACHE_MAXSIZE:-5G}
# Share the cache between checkouts in different folders (CI clones elsewhere): paths are hashed
# relative to the checkout, and the working directory is not part of the hash.
export CCACHE_BASEDIR=${CCACHE_BASEDIR:-$PWD}
export CCACHE_NOHASHDIR=${CCACHE_NOHASHDIR:-true}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE="$BUILD_TYPE" "$@" >/dev/null
# shellcheck disable=SC2086
cmake --build "$BUILD_DIR" -j "$JOBS" ${BUILD_TARGETS:+--target $BUILD_TARGETS}
