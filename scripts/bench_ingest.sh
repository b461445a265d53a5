#!/usr/bin/env bash
# Database build benchmark (docs/ingest.md): the 135-take demo database and the four-take ManipNet
# database with 2 jobs, then the ManipNet database again with the exact tree only (no distance grid) as
# the same-run baseline. Prints each build's closing summary (time and throughput per stage).
#   JOBS (default 2), BUILD_DIR (default build), OUT (default out/bench)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD_DIR=${BUILD_DIR:-build}
JOBS=${JOBS:-2}
OUT=${OUT:-out/bench}
INGEST=$BUILD_DIR/ingest/fingersynth-ingest
mkdir -p "$OUT"
if [ ! -f out/democap/manifest.json ]; then
  "$BUILD_DIR/democap/fingersynth-democap" --out out/democap >/dev/null
fi
# The baseline manifest: the ManipNet one with absolute paths and the grid switched off.
/usr/bin/python3 - "$OUT/manipnet_exact.json" <<'PY'
import json, pathlib, sys
src = pathlib.Path("examples/manipnet/manifest.json").resolve()
m = json.loads(src.read_text())
m.pop("$schema", None)
for t in m["takes"]:
    t["file"] = str((src.parent / t["file"]).resolve())
for c in m["classes"].values():
    c["mesh"] = str((src.parent / c["mesh"]).resolve())
m["build"] = {"distance_grid": {"enabled": False}}
pathlib.Path(sys.argv[1]).write_text(json.dumps(m, indent=2))
PY
run() {
  echo "== $1"
  /usr/bin/time -f "   (process: %e s wall, %M KiB max RSS)" \
    "$INGEST" build --manifest "$2" --out "$3" --jobs "$JOBS" 2>&1 | grep -v '^\s*\[' || true
}
run "demo database (135 takes)" out/democap/manifest.json "$OUT/democap.h5"
run "ManipNet database (4 takes)" examples/manipnet/manifest.json "$OUT/manipnet.h5"
run "ManipNet database, exact tree only (baseline)" "$OUT/manipnet_exact.json" "$OUT/manipnet_exact.h5"
