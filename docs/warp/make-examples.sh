#!/usr/bin/env bash
# Makes the README's before/after pair: a generated chessboard
# (scripts/chessboard.py) warped by its bent cage with each method.
#   docs/warp/make-examples.sh [BUILD_DIR]     (default build/release)
set -euo pipefail
cd "$(dirname "$0")/../.."
BUILD=${1:-build/release}
out=docs/warp
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
/usr/bin/python3 scripts/chessboard.py "$tmp" --size 192 --squares 8
cp "$tmp/chess.png" "$out/chess.png"
for m in mvc green harmonic; do
    "$BUILD/cagebind" warp "$tmp/chess.png" "$tmp/cage.txt" "$tmp/bend.txt" \
        -o "$out/bent-$m.png" --method "$m" -q
done
cp "$tmp/cage.txt" "$out/cage.txt"
cp "$tmp/bend.txt" "$out/bend.txt"
ls -l "$out"/*.png
