#!/usr/bin/env bash
# Quick start, first command: installs what is missing, builds, and runs the main job.
#
# The main job: the demo capture session is generated (out/democap), one take inspected, the demo database
# built from it with fingersynth-ingest (out/democap.h5: segmentation, corrected variants per class,
# features, kNN index) and described, one demo take's fingers synthesized from it, and the demo evaluation
# split scored against the baselines (out/eval/democap: results.md, plots/*.svg). Then the same for the real
# ManipNet capture in ../shared/data: its database (out/manipnet.h5) and the leave-one-take-out evaluation
# (out/eval/manipnet). In between, the service: fingersynth-server over the demo database, the demo
# evaluation takes synthesized through it with the client (out/quickstart/rpc), the server stopped.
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
echo "[quickstart] the viewer's page of that synthesis (open it in a browser) -> $OUT/synth_029_grasp_ball/view.html"
"$BIN" view "$OUT/synth_029_grasp_ball"
echo "[quickstart] evaluate the demo eval split (database of the train split, 6 methods) -> out/eval/democap"
"$BIN" eval --manifest out/democap/manifest.json --split eval --out out/eval/democap --jobs "${JOBS:-$(nproc)}"
echo "[quickstart] the viewer's pages of the evaluation (full method, per take) -> out/eval/democap/takes/index.html"
"$BIN" view out/eval/democap
# The service: a server over the demo database on a free loopback port, the demo evaluation takes
# synthesized through it by the client (BVH in, BVH out), then SIGTERM: it drains and exits 0.
SERVER=${BUILD_DIR:-build}/service/fingersynth-server
rm -f "$OUT/server.port"
echo "[quickstart] start fingersynth-server over out/democap.h5 (log: $OUT/server.log)"
"$SERVER" --db out/democap.h5 --listen 127.0.0.1:0 --port-file "$OUT/server.port" >"$OUT/server.stdout" 2>"$OUT/server.log" &
SERVER_PID=$!
trap 'kill "$SERVER_PID" 2>/dev/null || true' EXIT
for _ in $(seq 1 600); do [ -s "$OUT/server.port" ] && break; sleep 0.1; done
[ -s "$OUT/server.port" ] || { echo "[quickstart] the server did not start"; cat "$OUT/server.log"; exit 1; }
ADDR=127.0.0.1:$(cat "$OUT/server.port")
for _ in $(seq 1 600); do "$BIN" health --server "$ADDR" >/dev/null 2>&1 && break; sleep 0.1; done
"$BIN" health --server "$ADDR"
EVAL_TAKES=$(/usr/bin/python3 -c "import json; m = json.load(open('out/democap/manifest.json')); print(' '.join(t['file'] for t in m['takes'] if t.get('split') == 'eval'))")
for f in $EVAL_TAKES; do
  name=$(basename "$f" .take.json)
  echo "[quickstart] synthesize $name through the server -> $OUT/rpc/$name"
  "$BIN" synthesize --server "$ADDR" --take "out/democap/$f" --out "$OUT/rpc/$name" >"$OUT/rpc_$name.log"
  tail -n 1 "$OUT/rpc_$name.log"
done
echo "[quickstart] stop the server (SIGTERM)"
kill -TERM "$SERVER_PID"
wait "$SERVER_PID" && echo "[quickstart] server exited cleanly" || { echo "[quickstart] server exit code $?"; exit 1; }
trap - EXIT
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
