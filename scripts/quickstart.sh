#!/usr/bin/env bash
# Quick start, first command: installs what is missing, builds, and runs the main job.
#
# The main job: the demo capture session is generated (out/democap), one take inspected, the demo database
# built from it with fingersynth-ingest (out/democap.h5: segmentation, corrected variants per class,
# features, kNN index) and described, one demo take's fingers synthesized from it, and the demo evaluation
# split scored against the baselines (out/eval/democap: results.md, plots/*.svg). Then the same for the real
# ManipNet capture in ../shared/data: its database (out/manipnet.h5) and the leave-one-take-out evaluation
# (out/eval/manipnet).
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
echo "[quickstart] synthesize the fingers of a demo take from out/democap.h5 -> $OUT/synth_029_grasp_ball"
"$BIN" synthesize --db out/democap.h5 --take out/democap/takes/029_grasp_ball.take.json --out "$OUT/synth_029_grasp_ball"
echo "[quickstart] evaluate the demo eval split (database of the train split, 5 methods) -> out/eval/democap"
"$BIN" eval --manifest out/democap/manifest.json --split eval --out out/eval/democap --jobs "${JOBS:-$(nproc)}"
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
echo "[quickstart] leave-one-take-out evaluation on the ManipNet capture -> out/eval/manipnet"
"$BIN" eval --manifest examples/manipnet/manifest.json --leave-one-out --out out/eval/manipnet --jobs "${JOBS:-$(nproc)}"
echo "[quickstart] done: databases out/democap.h5 and out/manipnet.h5, evaluations in out/eval/, reports in $OUT/"
