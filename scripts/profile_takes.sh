#!/usr/bin/env bash
# Per-stage synthesis profile on one core, slowest take first (issue 16, item 1), of:
#   1. every shared ManipNet take in both modes of the unseen-capture protocol (known class;
#      --unseen-class), each synthesized from a database built in memory without it;
#   2. the demo evaluation split: every eval take of out/democap against a database of the train
#      takes (out/bench/profile/train.h5, built here once);
#   3. the demo eval takes that hold an object, with that object's mesh replaced by a YCB mesh
#      (../shared/data/ycb: real scans, ~15.7k triangles) of the nearest size, set on the demo
#      object's base and centre (the class stays, so the database's variants still apply).
# fingersynth-synth-bench --grid-only, median of REPEATS runs (the first run also builds what the
# engine keeps, e.g. frame indexes). Writes out/bench/profile/<set>_<take>.json, prints the table.
#   bash scripts/profile_takes.sh [REPEATS]      SETS="manipnet demo ycb" (default: all three)
set -euo pipefail
cd "$(dirname "$0")/.."
repeats=${1:-3}
sets=${SETS:-manipnet demo ycb}
bench=${BENCH:-build/bench/fingersynth-synth-bench}
ingest=${INGEST:-build/ingest/fingersynth-ingest}
data=${FINGERSYNTH_DATA_DIR:-../shared/data}
out=out/bench/profile
mkdir -p "$out"
if [[ " $sets " == *" manipnet "* ]]; then
  for take in cup1 mug1 cube_med2 cyl_med3; do
    for mode in known unseen; do
      flag=""; [ "$mode" = unseen ] && flag=--unseen-class
      echo "profiling $take ($mode)" >&2
      "$bench" --manifest examples/manipnet/manifest.json --take "$take" $flag --grid-only \
        --repeats "$repeats" --json "$out/manipnet-${mode}_${take}.json" > /dev/null
    done
  done
fi
if [[ " $sets " == *" demo "* || " $sets " == *" ycb "* ]]; then
  if [ ! -f out/democap/manifest.json ]; then
    build/democap/fingersynth-democap --out out/democap > /dev/null
  fi
  # The train takes' database, and the YCB-swapped eval takes (absolute paths throughout).
  /usr/bin/python3 - "$out" "$data/ycb" <<'PY'
import json, os, pathlib, sys
out, ycb = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]).resolve()
src = pathlib.Path("out/democap/manifest.json").resolve()
m = json.loads(src.read_text())
m.pop("$schema", None)
for c in m["classes"].values():
    c["mesh"] = str((src.parent / c["mesh"]).resolve())
evals = [t for t in m["takes"] if t.get("split") == "eval"]
for t in m["takes"]:
    t["file"] = str((src.parent / t["file"]).resolve())
m["takes"] = [t for t in m["takes"] if t.get("split") != "eval"]
(out / "train_manifest.json").write_text(json.dumps(m, indent=2))
(out / "demo_eval.txt").write_text("".join(str((src.parent / t["file"]).resolve()) + "\n" for t in evals))
# Demo class -> the YCB object nearest in size (bounding boxes, metres).
swap = {"bottle": "YcbMustardBottle", "can": "YcbTomatoSoupCan", "cup": "YcbMasterChefCan",
        "mug": "YcbPottedMeatCan", "box": "YcbGelatinBox", "ball": "YcbGelatinBox"}
def bounds(lines):
    vs = [list(map(float, l.split()[1:4])) for l in lines if l.startswith("v ")]
    return [min(v[i] for v in vs) for i in range(3)], [max(v[i] for v in vs) for i in range(3)]
(out / "ycb").mkdir(exist_ok=True)
listed = []
for t in evals:
    path = (src.parent / t["file"]).resolve()
    take = json.loads(path.read_text())
    take.pop("$schema", None)
    for mo in take["motions"]:
        mo["file"] = str((path.parent / mo["file"]).resolve())
    changed = False
    for c in take["colliders"]:
        if "file" in c["pose"]:  # an object track
            c["pose"]["file"] = str((path.parent / c["pose"]["file"]).resolve())
        mesh = (path.parent / c["mesh"]).resolve()
        c["mesh"] = str(mesh)
        if c["class"] not in swap:
            continue
        # The YCB mesh moved so that its base and centre sit where the demo object's do.
        lo, hi = bounds(mesh.read_text().splitlines())
        lines = (ycb / swap[c["class"]] / "mesh.obj").read_text().splitlines()
        ylo, yhi = bounds(lines)
        d = [(lo[0] + hi[0]) / 2 - (ylo[0] + yhi[0]) / 2, (lo[1] + hi[1]) / 2 - (ylo[1] + yhi[1]) / 2,
             lo[2] - ylo[2]]
        moved = []
        for l in lines:
            if l.startswith("v "):
                v = list(map(float, l.split()[1:4]))
                l = "v %.6f %.6f %.6f" % (v[0] + d[0], v[1] + d[1], v[2] + d[2])
            elif l.startswith("mtllib") or l.startswith("usemtl"):
                continue
            moved.append(l)
        target = out / "ycb" / (swap[c["class"]] + "_as_" + mesh.stem + ".obj")
        target.write_text("\n".join(moved) + "\n")
        c["mesh"] = str(target.resolve())
        c["unit_scale"] = 1.0  # YCB meshes are in metres
        changed = True
    if changed:
        dst = out / "ycb" / path.name
        dst.write_text(json.dumps(take, indent=2))
        listed.append(str(dst.resolve()))
(out / "ycb_eval.txt").write_text("".join(p + "\n" for p in listed))
PY
  if [ ! -f "$out/train.h5" ]; then
    echo "building the demo train database" >&2
    "$ingest" build --manifest "$out/train_manifest.json" --out "$out/train.h5" --quiet
  fi
  for set in demo ycb; do
    [[ " $sets " == *" $set "* ]] || continue
    while read -r take_file; do
      name=$(basename "$take_file" .take.json)
      echo "profiling $name ($set)" >&2
      "$bench" --db "$out/train.h5" --take-file "$take_file" --grid-only \
        --repeats "$repeats" --json "$out/${set}_${name}.json" > /dev/null
    done < "$out/${set}_eval.txt"
  done
fi
/usr/bin/python3 - "$out" $sets <<'PY'
import glob, json, os, sys
rows = []
for s in sys.argv[2:]:
    for f in sorted(glob.glob(os.path.join(sys.argv[1], s + "*_*.json"))):
        group, take = os.path.basename(f)[:-5].split("_", 1)
        g = json.load(open(f)).get("grid")
        if g is None:
            continue
        rows.append((g["realtime_factor"], take, group, g))
stages = ["prepare", "segment", "search", "cost", "graph", "combine", "contact", "correct", "smooth", "write"]
print("| take | set | frames | load + grids (s) | synthesis (s) | × real time | " +
      " | ".join(stages) + " |")
print("|---|---|---:|---:|---:|---:|" + "---:|" * len(stages))
for rt, take, group, g in sorted(rows):
    m = g["median"]
    print("| %s | %s | %d | %.3f | %.3f | %.1f | %s |" % (
        take, group, g["frames"], g["load_and_geometry_s"], m["total"], rt,
        " | ".join("%.3f" % m.get(s, 0.0) for s in stages)))
PY
