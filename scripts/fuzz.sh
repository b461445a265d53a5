#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, fuzz/README.md: clang-14, ASan + UBSan), seeds a corpus per
# target from real files, replays the kept crash inputs (fuzz/regressions/<target>/) and fuzzes each
# target for a bounded time. Exits non-zero when any target crashes, leaks, hits UBSan or times out,
# naming the input that did it. Safe to run again: corpora are kept, seeds re-copied.
#   FUZZ_SECONDS   seconds of fuzzing per target (default 60; 0: build, seed and replay only)
#   FUZZ_TARGETS   which targets (default: all five)
#   FUZZ_SEED      libFuzzer's random seed (default 1, so that a run is repeatable up to timing;
#                  0 lets libFuzzer pick one)
#   BUILD_DIR      the fuzz build (default build-fuzz); corpora in $BUILD_DIR/corpus/<target>,
#                  crash inputs in $BUILD_DIR/artifacts/<target>, logs in $BUILD_DIR/logs
#   CC, CXX        default clang-14, clang++-14 (read by CMake on the first configure only)
#   FINGERSYNTH_DATA_DIR  the real data (default ../shared/data); missing: an error under CI=true,
#                  a warning elsewhere (the seeds then come from the repository and the demo only)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BUILD_DIR=${BUILD_DIR:-build-fuzz}
FUZZ_SECONDS=${FUZZ_SECONDS:-60}
FUZZ_SEED=${FUZZ_SEED:-1}
TARGETS=${FUZZ_TARGETS:-fuzz_bvh fuzz_mesh fuzz_json fuzz_db fuzz_request}
DATA=${FINGERSYNTH_DATA_DIR:-$ROOT/../shared/data}
PY=/usr/bin/python3
export CC=${CC:-clang-14} CXX=${CXX:-clang++-14}
t_start=$(date +%s)

# (a) The fuzz build: the targets, the seed writer and the demo capture generator. Configured as
# scripts/test.sh configures it for the sanitizer run of the test suite (the same folder serves
# both), so that neither reconfigures the other.
BUILD_DIR=$BUILD_DIR JOBS=${JOBS:-2} \
  BUILD_TARGETS="$TARGETS fuzz_request_seeds fingersynth-democap fingersynth-ingest" \
  bash scripts/build.sh -DFINGERSYNTH_FUZZ=ON -DFINGERSYNTH_BUILD_BENCHMARKS=OFF
B=$ROOT/$BUILD_DIR
echo "fuzz.sh: built in $(($(date +%s) - t_start)) s"

# Sanitizers: stop at the first report; no leak or UBSan report is ignored.
export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:abort_on_error=1:detect_leaks=1:allocator_may_return_null=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}
# Leaks in third-party code that no caller owns, each explained in the file.
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$ROOT/fuzz/lsan.supp:print_suppressions=0}
# Symbolized stacks (Debian's llvm-14).
if [ -z "${ASAN_SYMBOLIZER_PATH:-}" ] && [ -x /usr/lib/llvm-14/bin/llvm-symbolizer ]; then
  export ASAN_SYMBOLIZER_PATH=/usr/lib/llvm-14/bin/llvm-symbolizer
fi

# (b) Seeds, made afresh in $B/seeds and copied into the kept corpora.
if [ ! -d "$DATA" ]; then
  if [ "${CI:-}" = true ]; then
    echo "fuzz.sh: the real data is missing ($DATA): needed under CI=true" >&2
    exit 1
  fi
  echo "fuzz.sh: warning: no real data at $DATA; seeding from the repository and the demo only" >&2
  DATA=
fi
S=$B/seeds
rm -rf "$S"
mkdir -p "$S"/{fuzz_bvh,fuzz_mesh,fuzz_json,fuzz_db,fuzz_request,db}
# A small demo capture session (5 takes: grasp_cup, gesture, rest_on_table, grasp_ball, touch_head)
# and a database of one of its takes cut short, kept in $B/seed-cache: the instrumented generator
# and ingest take ~40 s, and any version of them makes good seeds (FUZZ_RESEED=1 makes them anew).
C=$B/seed-cache
if [ "${FUZZ_RESEED:-0}" = 1 ] || [ ! -f "$C/demo_v1.1.h5" ]; then
  rm -rf "$C"
  mkdir -p "$C"
  "$B/democap/fingersynth-democap" --out "$C/demo" --takes 5 --seed 1 >/dev/null
  # Without the canonical meshes' distance grids (slow when instrumented; not what is fuzzed).
  $PY scripts/fuzz_seeds.py cut-demo "$C/demo" "$C/cap" 000_grasp_cup --frames 170:290 \
    --classes cup,table --no-grid
  "$B/ingest/fingersynth-ingest" build --manifest "$C/cap/manifest.json" \
    --out "$C/demo_v1.1.h5" --jobs 2 --quiet
fi
ln -s "$C/demo" "$S/demo"
for f in "$S"/demo/takes/*.bvh ${DATA:+$(find "$DATA" -name '*.bvh' | sort)}; do
  $PY scripts/fuzz_seeds.py bvh "$f" "$S/fuzz_bvh/seed_$(basename "$(dirname "$f")")_$(basename "$f")" \
    --frames 10
done
# Meshes of a few hundred faces (small files mutate fast; STL text is 6 times the OBJ).
for f in $(find -L "$S/demo/meshes" ${DATA:+"$DATA"} -name '*.obj' -size -12k | sort); do
  d=$S/mesh_$(basename "$(dirname "$f")")
  mkdir -p "$d"
  $PY scripts/fuzz_seeds.py mesh "$f" "$d"
  for m in "$d"/*; do mv "$m" "$S/fuzz_mesh/seed_$(basename "$d")_$(basename "$m")"; done
  rmdir "$d"
done
n=0
for f in "$S"/demo/takes/*.take.json "$ROOT"/examples/manipnet/*.take.json; do
  $PY scripts/fuzz_seeds.py prefix 0 "$f" "$S/fuzz_json/seed_take_$((n += 1))"
done
cat >"$S/hand_map.json" <<'JSON'
{"side": "right", "wrist": "WRIST",
 "fingers": {"thumb": ["THUMB_CMC_FE", "THUMB_CMC_AA", "THUMB_MCP_FE", "THUMB_IP_FE"],
             "index": ["INDEX_MCP", "INDEX_PIP_FE", "INDEX_DIP_FE"],
             "middle": ["MIDDLE_MCP", "MIDDLE_PIP_FE", "MIDDLE_DIP_FE"],
             "ring": ["RING_MCP", "RING_PIP_FE", "RING_DIP_FE"],
             "pinky": ["PINKY_MCP", "PINKY_PIP_FE", "PINKY_DIP_FE"]},
 "tips": {"index": "INDEX_TIP"}, "mirrored": false}
JSON
$PY scripts/fuzz_seeds.py prefix 1 "$S/hand_map.json" "$S/fuzz_json/seed_hand_map"
# Small real files the take seeds name (fuzz_json resolves relative names against this folder): a
# demo body clip and object track cut to 3 frames, a demo mesh, a ManipNet hand with its hand map.
F=$S/json_files
mkdir -p "$F"
$PY scripts/fuzz_seeds.py bvh "$S/demo/takes/000_grasp_cup.bvh" "$F/body.bvh" --frames 3
$PY scripts/fuzz_seeds.py bvh "$S/demo/takes/000_grasp_cup_cup.bvh" "$F/track.bvh" --frames 3
cp "$S/demo/meshes/box_m.obj" "$F/mesh.obj"
sed '/"tips"/d; s/\]},$/]}}/' "$S/hand_map.json" >"$F/hand_map.json"  # the tip is not in the file
cat >"$F/body.take.json" <<'JSON'
{"name": "body", "unit_scale": 0.01, "motions": [{"id": "body", "file": "body.bvh"}],
 "hands": [{"side": "left", "motion": "body"}, {"side": "right", "motion": "body", "hand_map": "auto"}],
 "colliders": [
  {"name": "cup", "class": "cup", "mesh": "mesh.obj", "unit_scale": 1.0, "pose": {"type": "track", "file": "track.bvh"}},
  {"name": "head", "class": "head", "shape": {"type": "capsule", "radius": 0.08, "length": 0.1},
   "pose": {"type": "joint", "motion": "body", "joint": "mixamorig:Head", "translation": [0, 0.09, 0.02], "rotation_wxyz": [1, 0, 0, 0]}},
  {"name": "ball", "class": "ball", "shape": {"type": "sphere", "radius": 0.04}, "pose": {"type": "static", "translation": [0.3, 1.0, 0.2]}},
  {"name": "table", "class": "table", "mesh": "mesh.obj", "pose": {"type": "static", "translation": [0, 0, 0.58], "rotation_wxyz": [0.7071, -0.7071, 0, 0]}}]}
JSON
$PY scripts/fuzz_seeds.py prefix 0 "$F/body.take.json" "$S/fuzz_json/seed_take_files_body"
if [ -n "$DATA" ]; then
  $PY scripts/fuzz_seeds.py bvh "$DATA/manipnet/cup1/rightHand.bvh" "$F/hand.bvh" --frames 3
  $PY scripts/fuzz_seeds.py bvh "$DATA/manipnet/cup1/cup1.bvh" "$F/hand_track.bvh" --frames 3
  cat >"$F/hand.take.json" <<'JSON'
{"name": "hand", "unit_scale": 0.1, "motions": [{"id": "right", "file": "hand.bvh"}],
 "hands": [{"side": "right", "motion": "right", "hand_map": "hand_map.json"}],
 "colliders": [{"name": "cup", "class": "cup", "mesh": "mesh.obj", "unit_scale": 1.0, "pose": {"type": "track", "file": "hand_track.bvh"}}]}
JSON
  $PY scripts/fuzz_seeds.py prefix 0 "$F/hand.take.json" "$S/fuzz_json/seed_take_files_hand"
fi
cat >"$S/files_manifest.json" <<'JSON'
{"name": "files", "takes": [{"file": "body.take.json"}, {"take": {"name": "inline", "motions": [{"id": "b", "file": "body.bvh"}], "unit_scale": 0.01}, "split": "eval"}],
 "classes": {"cup": {"mesh": "mesh.obj"}, "table": {"mesh": "mesh.obj", "unit_scale": 1.0}},
 "build": {"splits": ["train"], "variant_stride": 2}}
JSON
$PY scripts/fuzz_seeds.py prefix 2 "$S/files_manifest.json" "$S/fuzz_json/seed_manifest_files"
export FINGERSYNTH_FUZZ_JSON_FILES=$F
$PY scripts/fuzz_seeds.py prefix 2 "$S/demo/manifest.json" "$S/fuzz_json/seed_manifest_demo"
$PY scripts/fuzz_seeds.py prefix 2 "$ROOT/examples/manipnet/manifest.json" \
  "$S/fuzz_json/seed_manifest_manipnet"
# Databases: the golden format-1.0 file (tests/data/golden), the 1.1 file of one demo take cut short
# (above), and byte-changed copies of both (most fail HDF5's checksums, which is the point).
cp "$C/demo_v1.1.h5" "$S/db/demo_v1.1.h5"
cp tests/data/golden/database_v1.0.h5 "$S/db/golden_v1.0.h5"
for f in "$S"/db/*.h5; do
  cp "$f" "$S/fuzz_db/seed_$(basename "$f")"
  $PY scripts/fuzz_seeds.py mutate "$f" "$S/fuzz_db" --copies 6
done
for f in "$S"/fuzz_db/*.h5.*; do mv "$f" "$S/fuzz_db/seed_$(basename "$f")"; done
# Requests from the demo takes (cut to 120 frames by the seed writer).
"$B/fuzz/fuzz_request_seeds" "$S/fuzz_request" "$S"/demo/takes/*.take.json >/dev/null
for f in "$S"/fuzz_request/*; do
  case $(basename "$f") in seed_*) ;; *) mv "$f" "$S/fuzz_request/seed_$(basename "$f")" ;; esac
done
# The engine of fuzz_request serves the golden database (2 takes, both hands, free and interaction
# segments, classes cup and table).
export FINGERSYNTH_FUZZ_DB=${FINGERSYNTH_FUZZ_DB:-$S/db/golden_v1.0.h5}
echo "fuzz.sh: seeds ready after $(($(date +%s) - t_start)) s (engine database $FINGERSYNTH_FUZZ_DB)"

# Runs a target and removes the scratch files it names by its pid (fuzz/fuzz_util.h), which a
# target that stops on a finding or at -max_total_time leaves behind.
run_target() {
  local status=0 pid
  "$@" &
  pid=$!
  wait "$pid" || status=$?
  rm -rf /dev/shm/fingersynth_fuzz_*_"$pid" /dev/shm/fingersynth_fuzz_*_"$pid".* \
    "${TMPDIR:-/tmp}"/fingersynth_fuzz_*_"$pid" "${TMPDIR:-/tmp}"/fingersynth_fuzz_*_"$pid".*
  return "$status"
}

# (c) The kept crash inputs, once each; then (d) fuzzing.
failed=()
mkdir -p "$B/logs"
for t in $TARGETS; do
  bin=$B/fuzz/$t
  asan=$ASAN_OPTIONS
  # libhdf5 has no frame pointers: leak stacks through it need the slow unwinder for fuzz/lsan.supp
  # to see the HDF5 function that lost the memory.
  [ "$t" = fuzz_db ] && asan=$asan:fast_unwind_on_malloc=0
  if compgen -G "fuzz/regressions/$t/*" >/dev/null; then
    if ! ASAN_OPTIONS=$asan run_target "$bin" -timeout=10 -rss_limit_mb=2048 \
      fuzz/regressions/"$t"/* >"$B/logs/$t.regressions.log" 2>&1; then
      echo "fuzz.sh: $t fails on a kept regression input (fuzz/regressions/$t):" >&2
      tail -n 40 "$B/logs/$t.regressions.log" >&2
      failed+=("$t (regressions)")
      continue
    fi
    echo "fuzz.sh: $t: $(ls fuzz/regressions/"$t" | wc -l) regression inputs pass"
  fi
  [ "$FUZZ_SECONDS" -gt 0 ] || continue
  corpus=$B/corpus/$t
  artifacts=$B/artifacts/$t
  mkdir -p "$corpus" "$artifacts"
  cp "$S/$t"/* "$corpus/"
  # Long enough for the largest seed (the databases and requests are large), 64 KiB at least.
  max_len=$(find "$S/$t" -type f -printf '%s\n' | sort -n | tail -1)
  max_len=$((max_len + 4096 > 65536 ? max_len + 4096 : 65536))
  t0=$(date +%s)
  touch "$B/logs/$t.start"
  if ASAN_OPTIONS=$asan run_target "$bin" -seed="$FUZZ_SEED" -max_total_time="$FUZZ_SECONDS" \
      -timeout=10 -rss_limit_mb=2048 \
      -max_len="$max_len" -print_final_stats=1 -artifact_prefix="$artifacts/" "$corpus" \
      >"$B/logs/$t.log" 2>&1; then
    done_line=$(grep -E '^#[0-9]+[[:space:]]+DONE' "$B/logs/$t.log" | tail -1 | tr -s ' \t' ' ' || true)
    echo "fuzz.sh: $t: $(($(date +%s) - t0)) s, no finding (${done_line:-no DONE line})"
  else
    echo "fuzz.sh: $t FOUND A PROBLEM; its log: $B/logs/$t.log" >&2
    grep -v libprotobuf "$B/logs/$t.log" |
      grep -E 'ERROR|SUMMARY|runtime error|fuzz check failed|Test unit written' >&2 || true
    find "$artifacts" -type f -newer "$B/logs/$t.start" | while read -r a; do
      echo "fuzz.sh: crash input: $a" >&2
      echo "fuzz.sh:   reproduce: FINGERSYNTH_FUZZ_DB=$FINGERSYNTH_FUZZ_DB" \
        "FINGERSYNTH_FUZZ_JSON_FILES=$FINGERSYNTH_FUZZ_JSON_FILES $bin $a" >&2
    done
    failed+=("$t")
  fi
done
echo "fuzz.sh: done in $(($(date +%s) - t_start)) s"
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: FAILED: ${failed[*]}" >&2
  exit 1
fi
