#!/usr/bin/env bash
# Builds the libFuzzer targets (make fuzz) and runs each for SECONDS
# (default 60) on its seed corpus (tests/fuzz/corpus for fuzz_mesh,
# tests/fuzz/corpus_npy for fuzz_npy, tests/fuzz/corpus_npz for fuzz_npz,
# tests/fuzz/corpus_gltf for fuzz_gltf, tests/fuzz/corpus_cage2d for fuzz_cage2d).
# New inputs go to a scratch directory, never into the repository. Exits
# non-zero on any crash.
set -euo pipefail
cd "$(dirname "$0")/.."
secs=${1:-60}
make -s fuzz
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
for f in build/fuzz/fuzz_*; do
    name=$(basename "$f")
    corpus=tests/fuzz/corpus
    [ "$name" = fuzz_npy ] && corpus=tests/fuzz/corpus_npy
    [ "$name" = fuzz_npz ] && corpus=tests/fuzz/corpus_npz
    [ "$name" = fuzz_gltf ] && corpus=tests/fuzz/corpus_gltf
    [ "$name" = fuzz_cage2d ] && corpus=tests/fuzz/corpus_cage2d
    mkdir -p "$scratch/$name"
    echo "fuzz: $name for ${secs}s" >&2
    "$f" -max_total_time="$secs" -print_final_stats=1 -artifact_prefix="$scratch/" \
        "$scratch/$name" "$corpus" 2>"$scratch/$name.log" || {
        tail -n 40 "$scratch/$name.log" >&2
        echo "fuzz: $name found a failure" >&2
        exit 1
    }
    grep -E 'stat::number_of_executed_units' "$scratch/$name.log" | sed "s/^/fuzz: $name /" >&2
done
