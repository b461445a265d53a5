#!/usr/bin/env bash
# The command-line contract of docs/cli.md, against the real binaries: --version on every binary
# (the CMake project version), exit codes (0 ok, 1 failure, 2 usage, 3 server unreachable) and the
# --json output of `fingersynth health|info|query` and `fingersynth-ingest inspect` (parsed, and
# checked against the text output of the same command). Starts a server on 127.0.0.1 (ephemeral
# port) on the demo database; every wait is bounded.
#   cli_contract_test.sh VERSION DEMO_DB DEMO_DIR FINGERSYNTH INGEST SERVER DEMOCAP SYNTH_BENCH...
set -euo pipefail
version=$1 db=$2 demo=$3 cli=$4 ingest=$5 server=$6
shift 6
py=/usr/bin/python3
work=$(mktemp -d)
server_pid=
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null
  rm -rf "$work"
}
trap cleanup EXIT
# shellcheck source=tests/tools/expect.sh
source "$(dirname "$0")/expect.sh"

# --version: "NAME VERSION (source ID)", exit 0, on every binary.
for bin in "$cli" "$ingest" "$server" "$@"; do
  name=$(basename "$bin")
  expect_code 0 timeout 20 "$bin" --version
  grep -Eq "^$name $version \(source [0-9a-f]{7,}(-dirty)?\)$|^$name $version \(source unknown\)$" \
    "$work/out" || fail "$name --version printed: $(cat "$work/out")"
  # An unknown flag is a usage error.
  expect_code 2 timeout 20 "$bin" --no-such-flag
done
expect_code 2 timeout 20 "$ingest" build --manifest "$demo/manifest.json"  # --out missing
expect_code 1 timeout 20 "$ingest" inspect "$work/missing.h5"
grep -q "missing.h5" "$work/err" || fail "inspect of a missing file does not name it"

# fingersynth: a malformed input file is a failure of the work (1, naming the file), a wrong
# command line is usage (2): a flag combination, a value out of range, a choice that is not there.
takes=("$demo"/takes/*.take.json)
take=${takes[0]}
printf 'HIERARCHY\nROOT hips\n{\n  OFFSET 0 0\n' > "$work/cut.bvh"
expect_code 1 timeout 60 "$cli" synthesize --db "$db" --bvh "$work/cut.bvh" --out "$work/o1"
grep -q "cut.bvh" "$work/err" || fail "a truncated BVH is not named: $(cat "$work/err")"
printf '{"name": "t", "motions": [' > "$work/cut.take.json"
expect_code 1 timeout 60 "$cli" inspect "$work/cut.take.json"
grep -q "cut.take.json" "$work/err" || fail "a truncated take is not named: $(cat "$work/err")"
printf '{"name": "t", "name": "u"}' > "$work/dup.take.json"
expect_code 1 timeout 60 "$cli" inspect "$work/dup.take.json"
grep -q 'the key "name" appears twice' "$work/err" || fail "duplicate key: $(cat "$work/err")"
expect_code 1 timeout 60 "$cli" convert "$work/cut.bvh" "$work/x.glb"
expect_code 2 timeout 60 "$cli" synthesize --take "$take" --out "$work/o2"  # no --db/--server
expect_code 2 timeout 60 "$cli" synthesize --db "$db" --take "$take" --out "$work/o3" --search-k 0
grep -q "synthesis options" "$work/err" || fail "--search-k 0: $(cat "$work/err")"
expect_code 2 timeout 60 "$cli" synthesize --db "$db" --take "$take" --out "$work/o4" --object x.obj
expect_code 2 timeout 60 "$cli" convert "$take" "$work/x.bvh"
[ ! -e "$work/o1" ] && [ ! -e "$work/o3" ] || fail "a refused synthesize left an output folder"

# inspect --json agrees with the text output.
expect_code 0 timeout 60 "$ingest" inspect "$db"
cp "$work/out" "$work/inspect.txt"
expect_code 0 timeout 60 "$ingest" inspect --json "$db"
cp "$work/out" "$work/inspect.json"
$py - "$work/out" "$work/inspect.txt" <<'PY' || fail "inspect --json"
import json, re, sys
j = json.load(open(sys.argv[1]))
text = open(sys.argv[2]).read()
takes = int(re.search(r"takes (\d+), frames (\d+)", text).group(1))
frames = int(re.search(r"takes (\d+), frames (\d+)", text).group(2))
assert len(j["takes"]) == takes == 135, (len(j["takes"]), takes)
assert j["frames"] == frames, (j["frames"], frames)
assert j["build_id"] in text and j["manifest_hash"] in text
classes = re.search(r"classes:(.*)", text).group(1).split()
assert j["classes"] == classes, (j["classes"], classes)
for p in j["index"]["partitions"]:
    assert re.search(r"%s\s+%d segments" % (re.escape(p["name"]), p["segments"]), text), p
assert sum(p["segments"] for p in j["index"]["partitions"]) == j["segments"] > 0
for h in j["hands"]:
    assert sum(h["segments_by_class"].values()) > 0
print("inspect --json ok:", len(j["takes"]), "takes,", j["segments"], "segments")
PY

# A server that is not there: exit 3, and JSON that says so.
expect_code 3 timeout 60 "$cli" health --server 127.0.0.1:1 --json
$py -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["serving"] is False and j["status"] == "UNREACHABLE", j' "$work/out" || fail "health --json of nothing"
expect_code 3 timeout 60 "$cli" info --server 127.0.0.1:1

# A live server on the demo database.
"$server" --db "$db" --listen 127.0.0.1:0 --port-file "$work/port" > "$work/server.log" 2>&1 &
server_pid=$!
for _ in $(seq 1 600); do
  [ -s "$work/port" ] && break
  kill -0 "$server_pid" 2>/dev/null || fail "server exited: $(tail -5 "$work/server.log")"
  sleep 0.1
done
[ -s "$work/port" ] || fail "server did not listen within 60 s"
addr=127.0.0.1:$(cat "$work/port")
for _ in $(seq 1 600); do
  timeout 20 "$cli" health --server "$addr" > /dev/null 2>&1 && break
  sleep 0.1
done
expect_code 0 timeout 60 "$cli" health --server "$addr" --json
$py -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["serving"] is True and j["status"] == "SERVING", j' "$work/out" || fail "health --json"
expect_code 0 timeout 60 "$cli" info --server "$addr" --json
$py - "$work/out" "$work/inspect.json" <<'PY' || fail "info --json"
import json, sys
j = json.load(open(sys.argv[1]))
db = json.load(open(sys.argv[2]))
# The server serves the database inspect described.
assert j["build_id"] == db["build_id"], (j["build_id"], db["build_id"])
assert len(j["hands"]) == len(db["hands"]) > 0, (len(j["hands"]), len(db["hands"]))
print("info --json ok:", sorted(j.keys())[:8])
PY
takes=("$demo"/takes/*.take.json)
take=${takes[0]}
expect_code 0 timeout 60 "$cli" query --server "$addr" --take "$take" --k 7
grep -c "^segment" "$work/out" > "$work/text_count"
cp "$work/out" "$work/query.txt"
expect_code 0 timeout 60 "$cli" query --server "$addr" --take "$take" --k 7 --json
$py - "$work/out" "$work/query.txt" <<'PY' || fail "query --json"
import json, re, sys
j = json.load(open(sys.argv[1]))
lines = [l for l in open(sys.argv[2]) if l.startswith("segment")]
assert len(j["matches"]) == len(lines) == 7, (len(j["matches"]), len(lines))
for m, l in zip(j["matches"], lines):
    seg, dist = re.match(r"segment\s+(\d+)\s+distance\s+([0-9.]+)", l).groups()
    assert m["segment"] == int(seg) and abs(m["distance"] - float(dist)) < 1e-6, (m, l)
d = [m["distance"] for m in j["matches"]]
assert d == sorted(d), d
print("query --json ok")
PY
# The Python client as a pipeline installs it: the wheel the build made, into a folder of its own
# (Debian's system Python is externally managed), then its --version, health and info.
if [ -n "${FINGERSYNTH_WHEEL:-}" ]; then
  [ -f "$FINGERSYNTH_WHEEL" ] || fail "no wheel at $FINGERSYNTH_WHEEL"
  expect_code 0 timeout 120 $py -m pip install --quiet --no-deps --no-index --no-compile \
    --target "$work/site" "$FINGERSYNTH_WHEEL"
  for f in fingersynth_client/py.typed fingersynth/v1/fingersynth_pb2.pyi fingersynth/v1/py.typed; do
    [ -f "$work/site/$f" ] || fail "the wheel lacks $f"
  done
  pyc() { env -u PYTHONPATH PYTHONPATH="$work/site" timeout 60 $py -m fingersynth_client "$@"; }
  expect_code 0 pyc --version
  grep -Eq "^fingersynth_client $version \(source " "$work/out" || fail "python --version: $(cat "$work/out")"
  expect_code 0 pyc health --server "$addr" --json
  $py -c 'import json,sys; j=json.load(open(sys.argv[1])); assert j["serving"] is True, j' "$work/out" || fail "python health"
  expect_code 3 pyc health --server 127.0.0.1:1
  expect_code 2 pyc health
  expect_code 0 pyc info --server "$addr" --json
  $py - "$work/out" "$work/inspect.json" <<'PY' || fail "python info --json"
import json, sys
j, db = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
assert j["build_id"] == db["build_id"], (j["build_id"], db["build_id"])
print("python client (wheel) ok")
PY
fi
echo "cli contract ok"
