#!/usr/bin/env bash
# Runs every benchmark binary in BUILD/bench; each prints its own table.
set -euo pipefail
BUILD=${1:?usage: bench/run.sh BUILD_DIR}
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-$BUILD/pocl-cache}"
mkdir -p "$POCL_CACHE_DIR"
for b in "$BUILD"/bench/bench_*; do
    [ -x "$b" ] || continue
    case "$b" in *.o|*.d) continue;; esac
    echo "== $(basename "$b")"
    "$b"
    echo
done
