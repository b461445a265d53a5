#!/usr/bin/env bash
# Database build scaling (docs/scaling.md): the demo capture at 1×, 10× and 30× its 135 takes
# (fingersynth-democap --takes 135 / 1350 / 4050, seed 1), each built with 2 jobs; prints wall
# time, peak RSS (GNU time), takes/s, segments and file size per size. The sessions are generated
# once into $OUT (1× is out/democap's size: 110 MB; 10×: 1.1 GB; 30×: 3.3 GB of takes).
#   SIZES (default "1 10 30"), JOBS (default 2), BUILD_DIR (default build), OUT (default out/scale)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-2}
OUT=${OUT:-out/scale}
SIZES=${SIZES:-1 10 30}
mkdir -p "$OUT"
printf "| size | takes | segments | wall (s) | takes/s | peak RSS (MB) | file (MB) | RSS / file |\n|---|---:|---:|---:|---:|---:|---:|---:|\n"
for x in $SIZES; do
  dir="$OUT/demo$x"
  takes=$((135 * x))
  if [ ! -f "$dir/manifest.json" ]; then
    "$BUILD_DIR/democap/fingersynth-democap" --out "$dir" --takes "$takes" --seed 1 >/dev/null
  fi
  db="$OUT/demo$x.h5"
  /usr/bin/time -f "%e %M" -o "$OUT/time$x.txt" \
    "$BUILD_DIR/ingest/fingersynth-ingest" build --manifest "$dir/manifest.json" --out "$db" \
    --jobs "$JOBS" --quiet
  read -r wall rss_kb < "$OUT/time$x.txt"
  segs=$("$BUILD_DIR/ingest/fingersynth-ingest" inspect "$db" | awk '/segments:/ {for (i = 1; i <= NF; ++i) if ($i ~ /^[0-9]+$/) s += $i} END {print s}')
  size_mb=$(( $(stat -c %s "$db") / 1048576 ))
  /usr/bin/python3 - "$x" "$takes" "$segs" "$wall" "$rss_kb" "$size_mb" <<'PY'
import sys
x, takes, segs, wall, rss_kb, size_mb = sys.argv[1:]
rss = int(rss_kb) / 1024
print(f"| {x}× | {takes} | {segs} | {float(wall):.1f} | {int(takes) / float(wall):.2f} | {rss:.0f} | {size_mb} | {rss / max(1, int(size_mb)):.2f} |")
PY
done
