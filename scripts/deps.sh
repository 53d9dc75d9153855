#!/usr/bin/env bash
# Installs the Debian packages cagebind needs, in two tiers:
#   scripts/deps.sh          build, run and test (the README quick start,
#                            docker/Dockerfile): PACKAGES
#   scripts/deps.sh --test   the same plus the test-only tools (.ci/run,
#                            scripts/dev test): TEST_PACKAGES. Heavy tools that
#                            only tests use go here, never into the image;
#                            also schemathesis from PyPI, pinned, into its own
#                            venv (build/venv, for tests/schemathesis.sh).
# Idempotent: packages already present are skipped, so a second run costs
# one dpkg query.
set -euo pipefail

PACKAGES=(
  build-essential make pkg-config
  libmicrohttpd-dev libjansson-dev libcurl4-openssl-dev libssl-dev
  libpng-dev libjpeg62-turbo-dev
  libsqlite3-dev libzstd-dev zlib1g-dev
  opencl-headers ocl-icd-opencl-dev ocl-icd-libopencl1 pocl-opencl-icd clinfo
  libopenblas-dev libclblast-dev
  libcmocka-dev clang libclang-rt-14-dev
  python3 python3-numpy
  curl ca-certificates
)

# The formatter's output changes between major versions, so its major
# version is pinned by package name (Debian 12: clang-format-14) and checked
# below; scripts/format.sh calls clang-format-14.
CLANG_FORMAT_MAJOR=14
TEST_PACKAGES=(
  "clang-format-$CLANG_FORMAT_MAJOR"
  python3-venv
  # headless browser checks (tests/browser): Chromium driven through its
  # DevTools protocol over a WebSocket, under pytest
  chromium python3-websocket
  # the Python client's tests (client/python: pip install into a venv, pytest)
  python3-pytest
  python3-setuptools
  # the Blender add-on's headless test (tests/blender)
  blender
  man-db groff-base   # tests/cli_man.sh renders the man pages
)

# The API fuzzer of tests/schemathesis.sh; its checks and flags change
# between releases, so the version is pinned. It goes into a venv of its own
# under build/, never into the system's Python.
SCHEMATHESIS_VERSION=4.32.5
root=$(cd "$(dirname "$0")/.." && pwd)
VENV=${CB_VENV:-$root/build/venv}

tier=default
case "${1:-}" in
  "") ;;
  --test) tier=test; PACKAGES+=("${TEST_PACKAGES[@]}") ;;
  *) echo "usage: scripts/deps.sh [--test]" >&2; exit 2 ;;
esac

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

check_versions() {
  [ "$tier" = test ] || return 0
  local v
  v=$("clang-format-$CLANG_FORMAT_MAJOR" --version)
  case "$v" in
    *"version $CLANG_FORMAT_MAJOR."*) ;;
    *) echo "deps: expected clang-format $CLANG_FORMAT_MAJOR, got: $v" >&2; exit 1 ;;
  esac
}

install_venv() {
  [ "$tier" = test ] || return 0
  local have
  have=$("$VENV/bin/schemathesis" --version 2>/dev/null || true)
  case "$have" in *"version $SCHEMATHESIS_VERSION") return 0 ;; esac
  echo "deps: installing schemathesis $SCHEMATHESIS_VERSION into $VENV" >&2
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install --quiet --disable-pip-version-check \
    -c "$root/tests/schemathesis/constraints.txt" "schemathesis==$SCHEMATHESIS_VERSION"
  "$VENV/bin/schemathesis" --version
}

if [ "${#missing[@]}" -eq 0 ]; then
  check_versions
  install_venv
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "deps: installing ${missing[*]}" >&2
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
check_versions
install_venv
