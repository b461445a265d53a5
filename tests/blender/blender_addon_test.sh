#!/usr/bin/env bash
# Headless test of the Blender add-on against the CLI:
#   blender_addon_test.sh BLENDER FINGERSYNTH_CLI SERVER_BIN DEMO_DB DEMO_DIR PYTHONPATH_DIR \
#                         SOURCE_DIR ADDON_ZIP
# Starts a fingersynth-server on an ephemeral 127.0.0.1 port, synthesizes the demo take
# 029_grasp_ball with the CLI (the reference), then runs Blender headless with
# tests/blender/run_addon_test.py: the add-on (installed from ADDON_ZIP; built there with
# clients/blender/make_zip.py when missing) synthesizes the same take from the imported scene, and
# every keyed finger rotation must match, within 0.01°, the CLI's on the take the add-on exports
# (the CLI's on the take file itself is reported: the engine's segmentation is not continuous in
# its input, and Blender keeps single-precision keys; see run_addon_test.py). Local mode (the
# add-on running the CLI on DEMO_DB) is checked the same way.
set -euo pipefail
if [ $# -ne 8 ]; then
  echo "usage: $0 BLENDER FINGERSYNTH_CLI SERVER_BIN DEMO_DB DEMO_DIR PYTHONPATH_DIR SOURCE_DIR ADDON_ZIP" >&2
  exit 2
fi
BLENDER=$1 CLI=$2 SERVER=$3 DB=$4 DEMO=$5 PYDIR=$6 SRC=$7 ZIP=$8
TAKE="$DEMO/takes/029_grasp_ball.take.json"
for f in "$BLENDER" "$CLI" "$SERVER" "$DB" "$TAKE"; do
  [ -e "$f" ] || { echo "FAIL: $f not found" >&2; exit 1; }
done
elapsed() { awk -v a="$1" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }'; }
T0=$(date +%s.%N)
WORK=$(mktemp -d "${TMPDIR:-/tmp}/fingersynth_blender_test.XXXXXX")
SERVER_PID=""
cleanup() {
  if [ -n "$SERVER_PID" ] && kill -0 "$SERVER_PID" 2>/dev/null; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    for _ in $(seq 50); do kill -0 "$SERVER_PID" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$SERVER_PID" 2>/dev/null || true
  fi
  rm -rf "$WORK"
}
trap cleanup EXIT INT TERM

if [ ! -f "$ZIP" ]; then
  echo "note: $ZIP missing: building it"
  /usr/bin/python3 "$SRC/clients/blender/make_zip.py" --build-python "$PYDIR" --out "$ZIP"
fi

# The server, on an ephemeral port (bounded waits).
"$SERVER" --db "$DB" --listen 127.0.0.1:0 --port-file "$WORK/port" >"$WORK/server.log" 2>&1 &
SERVER_PID=$!
for _ in $(seq 300); do
  [ -s "$WORK/port" ] && break
  kill -0 "$SERVER_PID" 2>/dev/null || { cat "$WORK/server.log" >&2; echo "FAIL: the server exited" >&2; exit 1; }
  sleep 0.1
done
[ -s "$WORK/port" ] || { echo "FAIL: no port file after 30 s" >&2; exit 1; }
ADDR="127.0.0.1:$(cat "$WORK/port")"
SERVING=0
for _ in $(seq 240); do
  if timeout 10 "$CLI" health --server "$ADDR" >/dev/null 2>&1; then SERVING=1; break; fi
  kill -0 "$SERVER_PID" 2>/dev/null || { cat "$WORK/server.log" >&2; echo "FAIL: the server exited" >&2; exit 1; }
  sleep 0.5
done
[ "$SERVING" = 1 ] || { echo "FAIL: the server at $ADDR is not SERVING after 120 s" >&2; exit 1; }
echo "server $ADDR serving ($(elapsed $T0) s)"

# The reference: the CLI on the take.
T1=$(date +%s.%N)
timeout 180 "$CLI" synthesize --server "$ADDR" --take "$TAKE" --out "$WORK/cli" >"$WORK/cli.log" 2>&1 ||
  { cat "$WORK/cli.log" >&2; echo "FAIL: the CLI synthesis failed" >&2; exit 1; }
MOTION_ID=$(/usr/bin/python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["motions"][0]["id"])' "$TAKE")
CLI_BVH="$WORK/cli/$MOTION_ID.bvh"
[ -f "$CLI_BVH" ] || { echo "FAIL: the CLI wrote no $CLI_BVH" >&2; exit 1; }
echo "CLI reference: $CLI_BVH ($(elapsed $T1) s)"

# Blender, headless, with a private HOME so that installing the add-on touches no real config.
mkdir -p "$WORK/home"
T2=$(date +%s.%N)
set +e
HOME="$WORK/home" BLENDER_USER_CONFIG="$WORK/home/config" BLENDER_USER_SCRIPTS="$WORK/home/scripts" \
  timeout 240 "$BLENDER" -b --factory-startup --python-exit-code 1 \
  --python "$SRC/tests/blender/run_addon_test.py" -- "$ZIP" "$TAKE" "$CLI_BVH" "$ADDR" "$CLI" "$WORK" "$DB" \
  >"$WORK/blender.log" 2>&1
RC=$?
set -e
grep -v "^fingersynth: \|^Read prefs\|^Blender quit\|^$" "$WORK/blender.log" | tail -40
echo "Blender: exit $RC ($(elapsed $T2) s); total $(elapsed $T0) s"
if [ $RC -ne 0 ] || ! grep -q "^PASS" "$WORK/blender.log"; then
  echo "FAIL: the Blender add-on test failed (exit $RC)" >&2
  exit 1
fi
echo "PASS"
