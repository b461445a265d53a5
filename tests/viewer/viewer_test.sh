#!/usr/bin/env bash
# Screenshot test of the browser viewer (clients/viewer): builds the template (or takes
# FINGERSYNTH_VIEWER_HTML), fills it with the sample scene, shoots two frames in headless
# Chromium and checks the colour contract: hand and collider in both viewports, red capsules
# in a frame with penetration and none in a clean frame; then checks that a broken scene
# shows its error instead of a blank page.
#
# Environment:
#   FINGERSYNTH_VIEWER_HTML       a built template (fingersynth-viewer.html); default: build one
#   FINGERSYNTH_VIEWER_BUILD_DIR  where to build it (kept, so npm ci runs once); default: a temp dir
#   FINGERSYNTH_VIEWER_SHOTS_DIR  keep the screenshots there; default: a temp dir, removed on success
# Needs: node + npm (to build), chromium (apt-get install -y chromium), /usr/bin/python3.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
PY=/usr/bin/python3
[ -x "$PY" ] || PY=python3
WORK=$(mktemp -d "${TMPDIR:-/tmp}/fingersynth-viewer-test.XXXXXX")
SHOTS=${FINGERSYNTH_VIEWER_SHOTS_DIR:-$WORK/shots}
passed=0
failed=0

finish() {
  local rc=$?
  if [ "$rc" -eq 0 ] && [ "$failed" -eq 0 ]; then
    rm -rf "$WORK"
  else
    echo "viewer_test: work files kept in $WORK (screenshots in $SHOTS)" >&2
  fi
}
trap finish EXIT

ok() { echo "viewer_test: ok: $*"; passed=$((passed + 1)); }
bad() { echo "viewer_test: FAIL: $*" >&2; failed=$((failed + 1)); }

if ! command -v "${FINGERSYNTH_CHROMIUM:-chromium}" >/dev/null 2>&1; then
  echo "viewer_test: chromium not found; install it with: apt-get install -y chromium" >&2
  exit 1
fi

# 1. The template.
TEMPLATE=${FINGERSYNTH_VIEWER_HTML:-}
if [ -z "$TEMPLATE" ]; then
  BUILD=${FINGERSYNTH_VIEWER_BUILD_DIR:-$WORK/build}
  "$ROOT/clients/viewer/build.sh" "$BUILD"
  TEMPLATE=$BUILD/fingersynth-viewer.html
fi
if [ ! -f "$TEMPLATE" ]; then
  echo "viewer_test: no template at $TEMPLATE" >&2
  exit 1
fi
PLACEHOLDER='<script type="application/json" id="fingersynth-scene">__FINGERSYNTH_SCENE__</script>'
n=$(grep -cxF "$PLACEHOLDER" "$TEMPLATE" || true)
tokens=$(grep -o '__FINGERSYNTH_SCENE__' "$TEMPLATE" | wc -l)
bytes=$(wc -c <"$TEMPLATE")
if [ "$n" = 1 ] && [ "$tokens" = 1 ] && [ "$bytes" -lt 1572864 ]; then
  ok "template $TEMPLATE: placeholder line once, $bytes bytes"
else
  bad "template $TEMPLATE: placeholder line $n times, token $tokens times (want 1, 1), $bytes bytes (want < 1.5 MB)"
fi

# 2. The sample scene, and which frames penetrate.
"$PY" "$HERE/make_sample_scene.py" "$WORK/scene.json" --info >"$WORK/info.json"
CLEAN=30
PEN=65
if "$PY" -c 'import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if int(sys.argv[2]) in d["clean_frames"] and int(sys.argv[3]) in d["penetrating_frames"] and not d["captured_penetrating_frames"] else 1)' \
    "$WORK/info.json" "$CLEAN" "$PEN"; then
  ok "sample scene: frame $CLEAN clean, frame $PEN penetrating, captured skeleton clean"
else
  bad "sample scene: expected frame $CLEAN clean and frame $PEN penetrating ($(cat "$WORK/info.json"))"
fi
"$PY" "$HERE/fill_template.py" "$TEMPLATE" "$WORK/scene.json" "$WORK/page.html"

# 3. Screenshots and the colour contract.
if "$PY" "$HERE/screenshot.py" --html "$WORK/page.html" --frame "$CLEAN" --frame "$PEN" --out-dir "$SHOTS" --size 1280x720; then
  ok "screenshots of frames $CLEAN and $PEN"
  if "$PY" "$HERE/screenshot.py" check "$SHOTS/frame_$CLEAN.png" --red no; then
    ok "frame $CLEAN shows both hands and the mug, no red"
  else
    bad "frame $CLEAN (see $SHOTS/frame_$CLEAN.png)"
  fi
  if "$PY" "$HERE/screenshot.py" check "$SHOTS/frame_$PEN.png" --red yes; then
    ok "frame $PEN shows both hands, the mug and red penetrating capsules"
  else
    bad "frame $PEN (see $SHOTS/frame_$PEN.png)"
  fi
else
  bad "screenshots of frames $CLEAN and $PEN"
fi

# 4. A broken scene (a positions array one frame short) must show a readable error.
"$PY" - "$WORK/scene.json" "$WORK/broken.json" <<'EOF'
import base64, json, sys
s = json.load(open(sys.argv[1]))
sk = s["skeletons"][1]
raw = base64.b64decode(sk["positions"])
sk["positions"] = base64.b64encode(raw[: len(raw) - 4 * 3 * len(sk["joint_names"])]).decode()
json.dump(s, open(sys.argv[2], "w"))
EOF
"$PY" "$HERE/fill_template.py" "$TEMPLATE" "$WORK/broken.json" "$WORK/broken.html"
set +e
"$PY" "$HERE/screenshot.py" --html "$WORK/broken.html" --frame 0 --out-dir "$SHOTS/broken" >"$WORK/broken.out" 2>&1
rc=$?
set -e
if [ "$rc" = 1 ] && grep -q 'skeletons\[1\].positions: expected' "$WORK/broken.out"; then
  ok "a broken scene shows its error: $(grep -o 'scene.skeletons\[1\].positions: [^;]*' "$WORK/broken.out" | head -n 1)"
else
  bad "a broken scene: screenshot.py exited $rc, expected 1 with the positions error; it said: $(cat "$WORK/broken.out")"
fi

echo "viewer_test: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
