#!/usr/bin/env bash
# Builds the fingersynth viewer template: OUT_DIR/fingersynth-viewer.html, one self-contained
# page (three.js bundled and inlined) with the scene placeholder line in it.
# Usage: clients/viewer/build.sh OUT_DIR
# The pinned npm packages are installed into OUT_DIR/node_modules (npm ci), only when they are
# missing or package-lock.json changed. Quiet unless something fails.
set -euo pipefail

if [ $# -ne 1 ] || [ -z "$1" ]; then
  echo "usage: $0 OUT_DIR" >&2
  exit 2
fi
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
mkdir -p "$1"
OUT=$(cd "$1" && pwd)

for tool in node npm; do
  if ! command -v "$tool" >/dev/null 2>&1; then
    echo "clients/viewer/build.sh: '$tool' not found; install Node.js (node >= 18 and npm)" >&2
    exit 1
  fi
done

STAMP="$OUT/node_modules/.fingersynth-viewer-lock"
if [ ! -d "$OUT/node_modules" ] || ! cmp -s "$HERE/package-lock.json" "$STAMP" \
   || ! cmp -s "$HERE/package.json" "$OUT/package.json"; then
  cp "$HERE/package.json" "$HERE/package-lock.json" "$OUT/"
  LOG="$OUT/npm-ci.log"
  if ! (cd "$OUT" && npm ci --no-audit --no-fund) >"$LOG" 2>&1; then
    echo "clients/viewer/build.sh: 'npm ci' failed in $OUT (npm registry unreachable or lock invalid?); last lines of $LOG:" >&2
    tail -n 25 "$LOG" >&2
    rm -rf "$OUT/node_modules"
    exit 1
  fi
  cp "$HERE/package-lock.json" "$STAMP"
fi

node "$HERE/build.mjs" "$HERE/src" "$OUT"
