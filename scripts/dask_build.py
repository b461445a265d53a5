#!/usr/bin/python3
"""A sharded database build on a Dask cluster (docs/scaling.md).

Each shard is one task: `fingersynth-ingest build --shard I/N` in a worker process, writing its
partial database into a shared folder; then `fingersynth-ingest merge` joins them on the client.
The tasks are plain commands, so the same split maps onto any batch scheduler (docs/scaling.md).

    /usr/bin/python3 scripts/dask_build.py --ingest build/ingest/fingersynth-ingest \
        --manifest examples/manipnet/manifest.json --shards 2 --out out/db.h5
    # an existing cluster instead of a local one: --scheduler tcp://host:8786

Without --scheduler a LocalCluster of --workers processes (one thread each) runs on this machine.
Every task has a timeout (--task-timeout-s); the run fails, naming the shard and its stderr, if any
shard fails or times out. Exit status 0 only when the merged database was written.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import time


def run_shard(ingest, manifest, index, count, out_dir, jobs, exclude, timeout_s):
    """One task: builds shard index/count; returns (index, path, seconds)."""
    path = os.path.join(out_dir, "shard_%d_of_%d.h5" % (index, count))
    cmd = [ingest, "build", "--manifest", manifest, "--shard", "%d/%d" % (index, count),
           "--out", path, "--jobs", str(jobs), "--quiet"]
    for x in exclude:
        cmd += ["--exclude", x]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s)
    if proc.returncode != 0:
        raise RuntimeError("shard %d/%d failed (%d): %s" % (index, count, proc.returncode,
                                                             proc.stderr.strip()))
    return index, path, time.monotonic() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ingest", required=True, help="the fingersynth-ingest binary")
    ap.add_argument("--manifest", required=True)
    ap.add_argument("--shards", type=int, required=True, help="N: tasks (≥ 2)")
    ap.add_argument("--out", required=True, help="merged database to write (atomically)")
    ap.add_argument("--work-dir", help="folder for the partial databases (default: a temporary "
                    "folder beside --out, removed afterwards); must be shared by every worker")
    ap.add_argument("--scheduler", help="address of a running Dask scheduler (default: a local "
                    "cluster)")
    ap.add_argument("--workers", type=int, default=2, help="local cluster processes (default 2)")
    ap.add_argument("--jobs", type=int, default=1, help="threads per shard build (default 1)")
    ap.add_argument("--exclude", action="append", default=[], help="leave a take out (repeatable)")
    ap.add_argument("--task-timeout-s", type=float, default=3600,
                    help="a shard taking longer fails the run (default 3600)")
    args = ap.parse_args()
    if args.shards < 2:
        ap.error("--shards must be at least 2 (one shard is a plain build)")
    ingest = os.path.abspath(args.ingest)
    manifest = os.path.abspath(args.manifest)
    out = os.path.abspath(args.out)

    from dask.distributed import Client, LocalCluster  # Debian's python3-distributed

    cluster = None
    if args.scheduler:
        client = Client(args.scheduler)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")
        client = Client(cluster)
    own_dir = args.work_dir is None
    work = args.work_dir or tempfile.mkdtemp(prefix=".shards_", dir=os.path.dirname(out))
    os.makedirs(work, exist_ok=True)
    try:
        t0 = time.monotonic()
        futures = [client.submit(run_shard, ingest, manifest, i, args.shards, work, args.jobs,
                                 args.exclude, args.task_timeout_s, pure=False)
                   for i in range(args.shards)]
        paths = []
        for f in futures:
            index, path, seconds = f.result()
            print("shard %d/%d: %s (%.1f s)" % (index, args.shards, path, seconds), flush=True)
            paths.append(path)
        build_s = time.monotonic() - t0
        merge = subprocess.run([ingest, "merge", "--out", out] + paths, capture_output=True,
                               text=True, timeout=args.task_timeout_s)
        if merge.returncode != 0:
            print("merge failed: %s" % merge.stderr.strip(), file=sys.stderr)
            return 1
        print(merge.stdout.strip())
        print("shards %.1f s, merge %.1f s" % (build_s, time.monotonic() - t0 - build_s))
        return 0
    except Exception as e:  # a shard's RuntimeError or timeout, re-raised by f.result()
        print("dask build failed: %s" % e, file=sys.stderr)
        return 1
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
        if own_dir:
            for name in os.listdir(work):
                os.unlink(os.path.join(work, name))
            os.rmdir(work)


if __name__ == "__main__":
    sys.exit(main())
