#!/usr/bin/env bash
# Quick start, first command: installs what is missing, builds, and runs the main job.
#
# What the main job is grows with the project (see README "Status"). Today: the demo capture session is
# generated (out/democap), one take inspected, and the demo database built from it with fingersynth-ingest
# (out/democap.h5: segmentation, corrected variants per class, features, kNN index) and described; then the
# same for the real ManipNet capture in ../shared/data (out/manipnet.h5).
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
INGEST=${BUILD_DIR:-build}/ingest/fingersynth-ingest
for take in out/democap/takes/000_*.take.json; do
  echo "[quickstart] inspect $take"
  "$BIN" inspect "$take"
done
echo "[quickstart] build the demo database (135 takes) -> out/democap.h5"
"$INGEST" build --manifest out/democap/manifest.json --out out/democap.h5 --jobs "${JOBS:-$(nproc)}"
"$INGEST" inspect out/democap.h5
DATA=../shared/data/manipnet
if [ ! -d "$DATA" ]; then
  echo "[quickstart] ../shared/data is missing: the ManipNet database is not built."
  exit 0
fi
echo "[quickstart] inspect the ManipNet take cup1"
"$BIN" inspect examples/manipnet/cup1.take.json --report "$OUT/cup1.inspect.json"
echo "[quickstart] build the ManipNet database (4 takes) -> out/manipnet.h5"
"$INGEST" build --manifest examples/manipnet/manifest.json --out out/manipnet.h5 --jobs "${JOBS:-$(nproc)}"
"$INGEST" inspect out/manipnet.h5
echo "[quickstart] done: databases out/democap.h5 and out/manipnet.h5, reports in $OUT/"
