#!/usr/bin/env bash
# Quick start, first command: installs what is missing, builds, and runs the main job.
#
# What the main job is grows with the project (see README "Status"). Today: the demo capture session is
# generated (out/democap) and two of its takes inspected; then the core library runs on real capture:
# each ManipNet take in ../shared/data is inspected (hands, colliders, segmentation, the
# capture's own finger penetration) and its captured fingers are collision-corrected against the object,
# writing corrected BVH files and a JSON report per take under out/quickstart/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install_deps.sh
bash scripts/build.sh
BIN=${BUILD_DIR:-build}/tools/fingersynth
DEMOCAP=${BUILD_DIR:-build}/democap/fingersynth-democap
OUT=out/quickstart
mkdir -p "$OUT"
# The embedded demo capture (procedural, deterministic): generated once.
if [ ! -f out/democap/manifest.json ]; then
  echo "[quickstart] generating the demo capture session (135 takes) in out/democap"
  "$DEMOCAP" --out out/democap
fi
for take in out/democap/takes/000_*.take.json out/democap/takes/001_*.take.json; do
  echo "[quickstart] inspect $take"
  "$BIN" inspect "$take"
done
DATA=../shared/data/manipnet
if [ ! -d "$DATA" ]; then
  echo "[quickstart] ../shared/data is missing: built only (the embedded demo capture arrives with issue 3)."
  exit 0
fi
for take in cup1 mug1 cube_med2 cyl_med3; do
  echo "[quickstart] inspect $take"
  "$BIN" inspect "examples/manipnet/$take.take.json" --report "$OUT/$take.inspect.json"
  echo "[quickstart] correct $take"
  "$BIN" correct "examples/manipnet/$take.take.json" --out "$OUT/$take"
done
echo "[quickstart] done: reports and corrected BVH files are in $OUT/"
