#!/usr/bin/env bash
# FBX and glTF through Blender's own importers and exporters (clients/blender/fingersynth_convert.py):
# a demo body clip and a real ManipNet hand go BVH -> FBX -> BVH and BVH -> GLB -> BVH in Blender
# 3.4, and Blender's GLB is read by `fingersynth convert` (a glTF from another tool: skins, constant
# scale keys, no fingersynth extras); each result must keep every joint's world position at every
# frame, up to the one similarity transform of the axis and unit conventions, within 1e-4 of the
# skeleton's size (tests/blender/compare_bvh_geometry.py; 20 µm on a hand: BVH text and FBX floats
# round to a few µm, a wrong rotation moves joints by millimetres). Also the converter's exit codes.
#   convert_round_trip_test.sh BLENDER FINGERSYNTH SOURCE_DIR DEMO_DIR DATA_DIR
set -euo pipefail
blender=$1 cli=$2 src=$3 demo=$4 data=$5
py=/usr/bin/python3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
# shellcheck source=tests/tools/expect.sh
source "$src/tests/tools/expect.sh"
export HOME=$work  # Blender's user config stays out of the real home
convert() { timeout 300 "$blender" -b --factory-startup --python "$src/clients/blender/fingersynth_convert.py" -- "$@"; }
same() { expect_code 0 timeout 300 $py "$src/tests/blender/compare_bvh_geometry.py" "$1" "$2" --tolerance 1e-4; cat "$work/out"; }

body=$demo/takes/029_grasp_ball.bvh
hand=$data/manipnet/cup1/rightHand.bvh
[ -f "$hand" ] || { [ "${CI:-}" = true ] && fail "real data missing: $hand"; echo "SKIP the ManipNet hand: $hand missing"; hand=; }
for clip in "$body" $hand; do
  name=$(basename "$(dirname "$clip")")_$(basename "$clip" .bvh)
  scale=1
  [ "$clip" = "$hand" ] && scale=0.1  # ManipNet files are in decimetres
  expect_code 0 convert "$clip" "$work/$name.fbx" --unit-scale $scale
  expect_code 0 convert "$work/$name.fbx" "$work/$name.fbx.bvh" --unit-scale $scale
  same "$clip" "$work/$name.fbx.bvh"
  expect_code 0 convert "$clip" "$work/$name.glb" --unit-scale $scale
  fps=$($py -c "import sys; t = open(sys.argv[1]).read().split('Frame Time:')[1].split()[0]; print(round(1 / float(t), 6))" "$clip")
  expect_code 0 convert "$work/$name.glb" "$work/$name.glb.bvh" --unit-scale $scale --fps "$fps"
  same "$clip" "$work/$name.glb.bvh"
  # Blender's GLB read by fingersynth (written in metres; sampled at the clip's frame time).
  ft=$($py -c "print(1 / $fps)")
  expect_code 0 timeout 120 "$cli" convert "$work/$name.glb" "$work/$name.ours.bvh" --frame-time "$ft"
  same "$clip" "$work/$name.ours.bvh"
done
# Exit codes: a missing file (1, named), a format it does not write (2).
expect_code 1 convert "$work/missing.fbx" "$work/x.bvh"
grep -q "missing.fbx" "$work/err" || fail "the converter does not name the missing file"
expect_code 2 convert "$body" "$work/x.obj"
echo "convert_round_trip_test: ok"
