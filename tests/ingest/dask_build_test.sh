#!/usr/bin/env bash
# A sharded build on a local Dask cluster of 2 workers (scripts/dask_build.py) against a single
# build of the same manifest: `fingersynth-ingest inspect` must agree line for line but for the
# build id and time (tables, partition hashes, index parameters). Needs the ManipNet data.
#   dask_build_test.sh INGEST_BIN SOURCE_DIR DATA_DIR
set -euo pipefail
ingest=$1 src=$2 data=$3
if [ ! -d "$data/manipnet" ]; then
  if [ "${CI:-}" = "true" ]; then echo "real test data missing: $data/manipnet" >&2; exit 1; fi
  echo "real test data missing (set FINGERSYNTH_DATA_DIR): skipped"; exit 0
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
timeout 600 /usr/bin/python3 "$src/scripts/dask_build.py" --ingest "$ingest" \
  --manifest "$src/examples/manipnet/manifest.json" --shards 3 --workers 2 --out "$work/dask.h5"
timeout 600 "$ingest" build --manifest "$src/examples/manipnet/manifest.json" --out "$work/single.h5" \
  --quiet
"$ingest" inspect "$work/dask.h5" | grep -v "build id" | tail -n +2 > "$work/dask.txt"
"$ingest" inspect "$work/single.h5" | grep -v "build id" | tail -n +2 > "$work/single.txt"
diff "$work/single.txt" "$work/dask.txt"
grep -q "takes 4" "$work/dask.txt"
echo "dask build = single build"
