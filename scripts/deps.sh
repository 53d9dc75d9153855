#!/usr/bin/env bash
# Installs every Debian package that cagebind needs to build, test and run.
# Idempotent: packages already present are skipped, so a second run costs
# one dpkg query. Used by the README quick start, .ci/run and docker/Dockerfile.
set -euo pipefail

PACKAGES=(
  build-essential make pkg-config
  libmicrohttpd-dev libjansson-dev libcurl4-openssl-dev libssl-dev
  libsqlite3-dev libzstd-dev
  opencl-headers ocl-icd-opencl-dev ocl-icd-libopencl1 pocl-opencl-icd clinfo
  libopenblas-dev libclblast-dev
  libcmocka-dev clang libclang-rt-14-dev
  python3 python3-numpy
  curl ca-certificates
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ "${#missing[@]}" -eq 0 ]; then
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
