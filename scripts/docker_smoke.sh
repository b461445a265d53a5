#!/usr/bin/env bash
# Builds the Dockerfile's image and smoke-tests it: the container's health check turns healthy and
# `fingersynth health` and `fingersynth info` answer from the host. Only where a Docker engine runs
# (`docker info` answers); elsewhere it says so and exits 0 (the image is then untested, as
# docs/tools.md says). Every wait is bounded; the container is removed whatever happens.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v docker >/dev/null || ! timeout 20 docker info >/dev/null 2>&1; then
  echo "[docker] no Docker engine here: the image is not built or tested"
  exit 0
fi
BIN=${BUILD_DIR:-build}/tools/fingersynth
tag=fingersynth-smoke:$$
name=fingersynth-smoke-$$
cleanup() { docker rm -f "$name" >/dev/null 2>&1 || true; }
trap cleanup EXIT
echo "[docker] building $tag"
timeout 3600 docker build -q -t "$tag" --build-arg SOURCE_ID="$(git describe --always --dirty 2>/dev/null || echo unknown)" . >/dev/null
docker run -d --name "$name" -p 127.0.0.1::50051 "$tag" >/dev/null
port=$(docker port "$name" 50051/tcp | head -n 1 | sed 's/.*://')
for _ in $(seq 1 60); do
  state=$(docker inspect -f '{{.State.Health.Status}}' "$name")
  [ "$state" = healthy ] && break
  [ "$state" = unhealthy ] && { docker logs "$name" | tail -n 20; echo "[docker] unhealthy"; exit 1; }
  sleep 2
done
[ "$state" = healthy ] || { echo "[docker] not healthy after 120 s ($state)"; exit 1; }
"$BIN" health --server "127.0.0.1:$port"
"$BIN" info --server "127.0.0.1:$port" --json | /usr/bin/python3 -c 'import json, sys; j = json.load(sys.stdin); assert j, j'
echo "[docker] image $tag healthy and answering on port $port"
docker rmi -f "$tag" >/dev/null 2>&1 || true
