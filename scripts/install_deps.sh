#!/usr/bin/env bash
# Installs the Debian 12 packages fingersynth needs to build, test and run, when any is missing.
# Idempotent and quick when everything is there (no apt-get update then).
set -euo pipefail

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config git
  libeigen3-dev libcgal-dev libflann-dev libnanoflann-dev libhnswlib-dev libhdf5-dev liblz4-dev
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler libabsl-dev
  nlohmann-json3-dev libcli11-dev libgtest-dev libgmock-dev libbenchmark-dev libtinygltf-dev
  python3-numpy python3-matplotlib python3-grpcio python3-protobuf python3-jsonschema
  python3-distributed python3-pip python3-setuptools python3-wheel
  chromium fonts-dejavu-core blender openssl
  clang-14 libclang-rt-14-dev llvm-14 stress-ng  # the sanitizer and fuzz build, the CPU hog (scripts/test.sh)
)
# The viewer's page is built with Node.js and npm (clients/viewer): the machine's own when it has
# them, else Debian's.
if ! command -v npm >/dev/null 2>&1; then PACKAGES+=(nodejs npm); fi

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "[deps] all ${#PACKAGES[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "[deps] installing: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "[deps] done"
