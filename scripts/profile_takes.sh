#!/usr/bin/env bash
# Per-stage synthesis profile of every shared ManipNet take in both modes of the unseen-capture
# protocol (known class; --unseen-class), on one core, slowest take first (issue 16, item 1):
# each take synthesized from a database built in memory without it (fingersynth-synth-bench),
# median of REPEATS runs. Writes out/bench/profile/<take>_<mode>.json and prints the table.
#   bash scripts/profile_takes.sh [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
bench=${BENCH:-build/bench/fingersynth-synth-bench}
out=out/bench/profile
mkdir -p "$out"
for take in cup1 mug1 cube_med2 cyl_med3; do
  for mode in known unseen; do
    flag=""; [ "$mode" = unseen ] && flag=--unseen-class
    echo "profiling $take ($mode)" >&2
    "$bench" --manifest examples/manipnet/manifest.json --take "$take" $flag --grid-only \
      --repeats "$repeats" --json "$out/${take}_${mode}.json" > /dev/null
  done
done
/usr/bin/python3 - "$out" <<'PY'
import glob, json, os, sys
rows = []
for f in sorted(glob.glob(os.path.join(sys.argv[1], "*.json"))):
    take, mode = os.path.basename(f)[:-5].rsplit("_", 1)
    g = json.load(open(f))["grid"]
    rows.append((g["realtime_factor"], take, mode, g))
stages = ["prepare", "segment", "search", "cost", "graph", "combine", "contact", "correct", "smooth", "write"]
print("| take | mode | frames | load + grids (s) | synthesis (s) | × real time | " +
      " | ".join(stages) + " |")
print("|---|---|---:|---:|---:|---:|" + "---:|" * len(stages))
for rt, take, mode, g in sorted(rows):
    m = g["median"]
    print("| %s | %s | %d | %.3f | %.3f | %.1f | %s |" % (
        take, mode, g["frames"], g["load_and_geometry_s"], m["total"], rt,
        " | ".join("%.3f" % m.get(s, 0.0) for s in stages)))
PY
