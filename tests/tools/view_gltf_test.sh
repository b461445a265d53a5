#!/usr/bin/env bash
# glTF output, `fingersynth convert` and `fingersynth view` end to end on the demo database: a demo
# take synthesized in process writes <take>.glb beside its BVH; the GLB converts back to BVH with
# the synthesized motions' joints, channels and frames; the viewer's page of the output plays in
# headless Chromium and the screenshots of a free frame and a grasp show the hands and the collider
# in both viewports (the colour contract of clients/viewer/README.md); the page of a take alone
# too, and an evaluation output's pages; convert's errors name the file with the documented exit
# codes. Every wait is bounded.
#   view_gltf_test.sh FINGERSYNTH DEMO_DB DEMO_DIR VIEWER_TEMPLATE SOURCE_DIR
set -euo pipefail
cli=$1 db=$2 demo=$3 template=$4 src=$5
py=/usr/bin/python3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# shellcheck source=tests/tools/expect.sh
source "$(dirname "$0")/expect.sh"
[ -f "$template" ] || fail "no viewer template at $template (the fingersynth_viewer target)"
take=029_grasp_ball
syn=$work/syn
expect_code 0 timeout 300 "$cli" synthesize --db "$db" --take "$demo/takes/$take.take.json" --out "$syn"
[ -s "$syn/$take.glb" ] || fail "synthesize wrote no $take.glb"
grep -q "wrote $syn/$take.glb" "$work/out" || fail "synthesize does not say it wrote the GLB"

# The GLB's motions as BVH: the synthesized ones have the output's hierarchy and frames.
expect_code 0 timeout 120 "$cli" convert "$syn/$take.glb" "$work/back"
n=0
for bvh in "$syn"/*.bvh; do
  id=$(basename "$bvh")
  [ -f "$work/back/$id" ] || fail "the GLB has no motion ${id%.bvh}"
  diff <(grep -E '^\s*(ROOT|JOINT|CHANNELS|End Site|Frames:)' "$bvh") \
       <(grep -E '^\s*(ROOT|JOINT|CHANNELS|End Site|Frames:)' "$work/back/$id") >/dev/null ||
    fail "$id: hierarchy or frames differ after BVH -> glTF -> BVH"
  n=$((n + 1))
done
[ "$n" -ge 1 ] || fail "no synthesized BVH"
# A BVH converts to GLB and back (the library's round trip within 0.01 deg: tests/core/gltf_test.cc).
first=$(ls "$syn"/*.bvh | head -n 1)
expect_code 0 timeout 60 "$cli" convert "$first" "$work/one.glb"
expect_code 0 timeout 60 "$cli" convert "$work/one.glb" "$work/one.bvh"
# convert's errors: usage (2) for what it cannot convert, failure (1) for a missing file, naming it.
expect_code 2 timeout 20 "$cli" convert "$work/notes.txt" "$work/x.glb"
expect_code 1 timeout 20 "$cli" convert "$work/missing.bvh" "$work/x.glb"
grep -q "missing.bvh" "$work/err" || fail "convert of a missing file does not name it"
expect_code 2 timeout 20 "$cli" convert "$first" "$work/x.bvh"
expect_code 2 timeout 20 "$cli" convert "$work/one.glb" "$work/x.bvh" --motion no_such_motion
grep -q "no_such_motion" "$work/err" || fail "convert --motion of a missing motion does not name it"

# The viewer's page of the output: a free frame (100) and the middle of the first grasp.
expect_code 0 timeout 300 "$cli" view "$syn" --template "$template"
[ -s "$syn/view.html" ] || fail "view wrote no page"
grasp=$($py -c "
import json, sys
r = json.load(open(sys.argv[1]))
seg = [s['frames'] for h in r['hands'] for s in h['segments'] if s['kind'] == 'interaction']
print((seg[0][0] + seg[0][1]) // 2)" "$syn/report.json")
expect_code 0 timeout 200 $py "$src/tests/viewer/screenshot.py" --html "$syn/view.html" \
  --frame 100 --frame "$grasp" --out-dir "$work/shots"
expect_code 0 timeout 120 $py "$src/tests/viewer/screenshot.py" check \
  "$work/shots/frame_100.png" "$work/shots/frame_$grasp.png" --red any
cat "$work/out"
grep -c "captured: hand" "$work/out" | grep -q 2 || fail "the output's page does not show the captured hands beside it"
# A take alone: one skeleton (the capture).
expect_code 0 timeout 300 "$cli" view "$demo/takes/$take.take.json" --template "$template" \
  --out "$work/take.html" --last 200
expect_code 0 timeout 100 $py "$src/tests/viewer/screenshot.py" --html "$work/take.html" \
  --frame 100 --out-dir "$work/take_shots"
expect_code 0 timeout 60 $py "$src/tests/viewer/screenshot.py" check "$work/take_shots/frame_100.png"
cat "$work/out"
# An evaluation output: the full method's output per take as a synthesis output folder, and a page
# per take with an index; capsules from the report's own hand model (no note about defaults).
expect_code 0 timeout 600 "$cli" eval --db "$db" --takes "$demo/takes/$take.take.json" \
  --methods full mean_pose --out "$work/eval"
[ -s "$work/eval/takes/$take/report.json" ] || fail "eval wrote no takes/$take/report.json"
ls "$work/eval/takes/$take/"*.bvh >/dev/null || fail "eval wrote no takes/$take/*.bvh"
expect_code 0 timeout 300 "$cli" view "$work/eval" --template "$template"
[ -s "$work/eval/takes/$take/view.html" ] || fail "view of the evaluation wrote no page for $take"
grep -q "$take/view.html" "$work/eval/takes/index.html" || fail "the evaluation's index does not link $take"
if grep -q "default one" "$work/out"; then fail "view did not use the report's hand model"; fi
expect_code 2 timeout 60 "$cli" view "$work/eval" --template "$template" --out "$work/x.html"
# Pages for the docs when asked: FINGERSYNTH_VIEW_SHOTS=DIR keeps the screenshots.
if [ -n "${FINGERSYNTH_VIEW_SHOTS:-}" ]; then
  mkdir -p "$FINGERSYNTH_VIEW_SHOTS" && cp "$work/shots"/*.png "$FINGERSYNTH_VIEW_SHOTS/"
fi
echo "view_gltf_test: ok ($n motions round-tripped, frames 100 and $grasp shot)"
