#!/usr/bin/env bash
# Fetches real test meshes (OFF) from Debian's libcgal-demo package into
# DIR/meshes (default build/data/meshes) without installing the package or
# its dependencies. The meshes are never committed to the repository.
set -euo pipefail
dest=${1:-build/data}
if [ -d "$dest/meshes" ] && [ -n "$(ls "$dest/meshes" 2>/dev/null)" ]; then exit 0; fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
chmod 755 "$tmp"
( cd "$tmp" && apt-get download -q libcgal-demo >/dev/null 2>&1 ) || {
    [ "$(id -u)" -eq 0 ] && apt-get update -qq >/dev/null 2>&1 || true
    ( cd "$tmp" && apt-get download -q libcgal-demo >/dev/null )
}
dpkg-deb -x "$tmp"/libcgal-demo_*.deb "$tmp/x"
mkdir -p "$dest"
tar -xzf "$tmp/x/usr/share/doc/libcgal-dev/data.tar.gz" -C "$tmp" data/meshes
mkdir -p "$dest/meshes"
cp "$tmp"/data/meshes/*.off "$dest/meshes/"
echo "fetched $(ls "$dest/meshes" | wc -l) meshes into $dest/meshes" >&2
