#!/usr/bin/env bash
# glTF through `cagebind bind` and `deform`: a .glb of two meshes (a floor
# first, then a sheet with normals, texture coordinates and a material),
# bound by name (--gltf-mesh) and deformed by a sheared cage. The output
# .glb is the input with the sheet's positions, their min / max and its
# normals replaced: every other JSON value and buffer byte is the input's.
# Also .gltf output, glTF cages, the errors a user meets, and the same
# through a daemon on a loopback port. Prints TAP lines.
set -u
BUILD=${1:?usage: cli_gltf.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"
P=/usr/bin/python3

cube_cage "$T/cage.obj"
# The shear z += 0.5 x turns the plane z = 0 into z = 0.5 x, unit normal
# (-1, 0, 2) / sqrt(5).
awk '/^v /{printf "v %s %s %.17g\n", $2, $3, $4 + 0.5 * $2; next} {print}' "$T/cage.obj" >"$T/shear.obj"

# The GLB: a 6 x 6 grid of vertices at z = 0 (50 triangles) with NORMAL,
# TEXCOORD_0 and u16 indices, after a floor quad; nodes, a material.
"$P" - "$T" <<'PY'
import json, struct, sys
T = sys.argv[1]
N = 5
pos, uv, idx = [], [], []
for j in range(N + 1):
    for i in range(N + 1):
        pos += [-0.8 + 1.6 * i / N, -0.8 + 1.6 * j / N, 0.0]
        uv += [i / N, j / N]
for j in range(N):
    for i in range(N):
        a = j * (N + 1) + i
        idx += [a, a + 1, a + N + 2, a, a + N + 2, a + N + 1]
nv = (N + 1) ** 2
b = struct.pack('<%df' % len(pos), *pos)
b += struct.pack('<%df' % (3 * nv), *([0.0, 0.0, 1.0] * nv))
b += struct.pack('<%df' % len(uv), *uv)
b += struct.pack('<%dH' % len(idx), *idx)
b += b'\0' * (-len(b) % 4)
floor_at = len(b)
b += struct.pack('<12f', -0.9, -0.9, -0.9, 0.9, -0.9, -0.9, 0.9, 0.9, -0.9, -0.9, 0.9, -0.9)
b += struct.pack('<6H', 0, 1, 2, 0, 2, 3) + b'\0\0'
o = 0
views = []
for n in (12 * nv, 12 * nv, 8 * nv, 2 * len(idx)):
    views.append({"buffer": 0, "byteOffset": o, "byteLength": n}); o += n
views.append({"buffer": 0, "byteOffset": floor_at, "byteLength": 48})
views.append({"buffer": 0, "byteOffset": floor_at + 48, "byteLength": 12})
doc = {
    "asset": {"version": "2.0", "generator": "cli_gltf.sh"},
    "scene": 0, "scenes": [{"nodes": [0, 1]}],
    "nodes": [{"mesh": 0, "name": "floor"}, {"mesh": 1, "rotation": [0, 0, 0.7071068, 0.7071068]}],
    "materials": [{"name": "paper", "pbrMetallicRoughness": {"baseColorFactor": [1, 0.5, 0.25, 1]}}],
    "meshes": [
        {"name": "Floor", "primitives": [{"attributes": {"POSITION": 4}, "indices": 5}]},
        {"name": "Sheet", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                          "indices": 3, "material": 0, "mode": 4}]}],
    "accessors": [
        {"bufferView": 0, "componentType": 5126, "count": nv, "type": "VEC3",
         "min": [-0.8, -0.8, 0], "max": [0.8, 0.8, 0]},
        {"bufferView": 1, "componentType": 5126, "count": nv, "type": "VEC3"},
        {"bufferView": 2, "componentType": 5126, "count": nv, "type": "VEC2"},
        {"bufferView": 3, "componentType": 5123, "count": len(idx), "type": "SCALAR"},
        {"bufferView": 4, "componentType": 5126, "count": 4, "type": "VEC3",
         "min": [-0.9, -0.9, -0.9], "max": [0.9, 0.9, -0.9]},
        {"bufferView": 5, "componentType": 5123, "count": 6, "type": "SCALAR"}],
    "bufferViews": views,
    "buffers": [{"byteLength": len(b)}],
}
j = json.dumps(doc, indent=1).encode()
j += b' ' * (-len(j) % 4)
glb = b'glTF' + struct.pack('<II', 2, 28 + len(j) + len(b)) + struct.pack('<I', len(j)) + b'JSON' + j
glb += struct.pack('<I', len(b)) + b'BIN\0' + b
open(T + '/scene.glb', 'wb').write(glb)
ext = dict(doc, buffers=[{"byteLength": len(b), "uri": "scene.bin"}])
open(T + '/ext.gltf', 'w').write(json.dumps(ext))
PY

"$CB" bind "$T/scene.glb" "$T/cage.obj" --gltf-mesh Sheet --engine cpu --dtype f64 -o "$T/w.npy" -q
check "bind the glTF mesh named Sheet" test $? -eq 0
check "the sidecar counts its 36 vertices" grep -q '"points": *36' "$T/w.json"
"$CB" deform "$T/scene.glb" "$T/w.npy" "$T/shear.obj" --gltf-mesh Sheet --engine cpu -o "$T/out.glb" -q
check "deform writes a .glb" test $? -eq 0

# Python without numpy: the GLB's JSON and BIN chunk.
cat >"$T/glb.py" <<'PY'
import json, struct
def glb(path):
    d = open(path, 'rb').read()
    assert d[:4] == b'glTF' and struct.unpack('<I', d[8:12])[0] == len(d)
    jl = struct.unpack('<I', d[12:16])[0]
    doc = json.loads(d[20:20 + jl])
    bl = struct.unpack('<I', d[20 + jl:24 + jl])[0]
    return doc, d[28 + jl:28 + jl + bl]
def floats(b, off, n):
    return struct.unpack('<%df' % n, b[off:off + 4 * n])
PY
gcheck() { # description, python code using a (input) and b (output)
    local d=$1; shift
    if "$P" -c "import sys; sys.path.insert(0, '$T'); from glb import *
a, abin = glb('$T/scene.glb'); b, bbin = glb('$T/out.glb')
$1"; then ok "$d"; else fail "$d"; fi
}
gcheck "the positions are the sheared ones (z = 0.5 x)" '
p = floats(bbin, 0, 108)
assert all(abs(p[3*i+2] - 0.5 * p[3*i]) < 1e-6 for i in range(36)), p'
gcheck "POSITION min / max are those of the new positions (as floats)" '
p = floats(bbin, 0, 108)
acc = b["accessors"][0]
f32 = lambda v: [struct.unpack("<f", struct.pack("<f", x))[0] for x in v]
assert f32(acc["min"]) == [min(p[k::3]) for k in range(3)], acc
assert f32(acc["max"]) == [max(p[k::3]) for k in range(3)], acc'
gcheck "the normals are recomputed: (-1, 0, 2) / sqrt(5)" '
import math
n = floats(bbin, 432, 108)
s = 1 / math.sqrt(5)
assert all(abs(n[3*i] + s) < 1e-6 and abs(n[3*i+1]) < 1e-6 and abs(n[3*i+2] - 2*s) < 1e-6 for i in range(36)), n'
gcheck "texture coordinates, indices and the floor keep their bytes" '
assert len(abin) == len(bbin) and abin[864:] == bbin[864:]'
gcheck "every JSON value but the positions min / max is the input one" '
del a["accessors"][0]["min"], a["accessors"][0]["max"], b["accessors"][0]["min"], b["accessors"][0]["max"]
assert a == b'

"$CB" deform "$T/scene.glb" "$T/w.npy" "$T/shear.obj" --gltf-mesh Sheet --engine cpu -o "$T/out.gltf" -q
check "a .gltf output embeds the buffer as a data: URI" "$P" -c "
import base64, json, sys; sys.path.insert(0, '$T'); from glb import *
g = json.load(open('$T/out.gltf')); b, bbin = glb('$T/out.glb')
u = g['buffers'][0]['uri']
assert u.startswith('data:application/octet-stream;base64,')
assert base64.b64decode(u.split(',', 1)[1]) == bbin[:g['buffers'][0]['byteLength']]"
"$CB" deform "$T/out.gltf" "$T/w.npy" "$T/cage.obj" --gltf-mesh Sheet --engine cpu -o "$T/back.obj" -q 2>"$T/err"
check "a .gltf reads back (deformed again into an OBJ)" sh -c "[ \$(grep -c '^v ' '$T/back.obj') = 36 ]"

"$CB" deform "$T/scene.glb" "$T/w.npy" "$T/shear.obj" --gltf-mesh Sheet -o "$T/x.glb" --drop-normals 2>"$T/err"
check "--drop-normals with a glTF output is a usage error" sh -c "[ $? = 2 ] && grep -q 'keeps its NORMAL' '$T/err'"
"$CB" bind "$T/ext.gltf" "$T/cage.obj" -o "$T/e.npy" 2>"$T/err"
rc=$?
check "an external buffer is refused, naming the file and the JSON member" \
    sh -c "[ $rc = 2 ] && grep -q 'ext.gltf: buffers\[0\].uri: external files are not supported' '$T/err'"
"$CB" bind "$T/scene.glb" "$T/cage.obj" --gltf-mesh Nope -o "$T/e.npy" 2>"$T/err"
rc=$?
check "an unknown mesh name lists the names there are" \
    sh -c "[ $rc = 2 ] && grep -q 'no mesh named \"Nope\" (meshes: \"Floor\", \"Sheet\")' '$T/err'"
"$CB" deform "$T/scene.glb" "$T/w.npy" "$T/shear.obj" -o "$T/x.glb" 2>"$T/err"
rc=$?
check "without --gltf-mesh the first mesh is read (4 vertices, not the weights' 36)" \
    sh -c "[ $rc = 2 ] && grep -q 'has 4 vertices but the weights were computed for 36' '$T/err'"

# Cages may be glTF too: the cube and its shear as .glb, the result the same.
"$P" - "$T" <<'PY'
import json, struct, sys
T = sys.argv[1]
def glb_of(obj, out):
    v, f = [], []
    for line in open(obj):
        w = line.split()
        if w and w[0] == "v": v.append([float(x) for x in w[1:4]])
        if w and w[0] == "f":
            q = [int(x) - 1 for x in w[1:]]
            for k in range(1, len(q) - 1): f += [q[0], q[k], q[k + 1]]
    pos = b"".join(struct.pack("<3f", *p) for p in v)
    buf = pos + struct.pack("<%dI" % len(f), *f)
    doc = {"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(v), "type": "VEC3",
                          "min": [min(c) for c in zip(*v)], "max": [max(c) for c in zip(*v)]},
                         {"bufferView": 1, "componentType": 5125, "count": len(f), "type": "SCALAR"}],
           "bufferViews": [{"buffer": 0, "byteLength": len(pos)},
                           {"buffer": 0, "byteOffset": len(pos), "byteLength": 4 * len(f)}],
           "buffers": [{"byteLength": len(buf)}]}
    j = json.dumps(doc).encode(); j += b" " * (-len(j) % 4)
    open(out, "wb").write(b"glTF" + struct.pack("<II", 2, 28 + len(j) + len(buf)) + struct.pack("<I", len(j))
                          + b"JSON" + j + struct.pack("<I", len(buf)) + b"BIN\0" + buf)
glb_of(T + "/cage.obj", T + "/cage.glb")
glb_of(T + "/shear.obj", T + "/shear.glb")
PY
"$CB" check "$T/cage.glb" >"$T/check.out"
check "cagebind check accepts a .glb cage" grep -q 'verdict *ok' "$T/check.out"
"$CB" bind "$T/scene.glb" "$T/cage.glb" --gltf-mesh Sheet --engine cpu --dtype f64 -o "$T/wg.npy" -q &&
    "$CB" deform "$T/scene.glb" "$T/wg.npy" "$T/shear.glb" --gltf-mesh Sheet --engine cpu -o "$T/outg.glb" -q
check "bound to a .glb cage and deformed by a .glb cage: the same positions" "$P" -c "
import sys; sys.path.insert(0, '$T'); from glb import *
a, abin = glb('$T/out.glb'); b, bbin = glb('$T/outg.glb')
p, q = floats(abin, 0, 108), floats(bbin, 0, 108)
assert max(abs(x - y) for x, y in zip(p, q)) < 1e-6"

# Through a server: the upload's first mesh (the floor) is bound, and the
# deformed answer is the .glb with only the floor's positions changed.
if start_daemon --workers 1; then
    "$CB" --server "$URL" bind "$T/scene.glb" "$T/cage.obj" --method mvc --precision fp64 \
        --dtype f64 -o "$T/rw.npy" --json >"$T/rbind.out" 2>"$T/err"
    bid=$(sed -n 's/^  "id": "\(sha256:[0-9a-f]*\)",*$/\1/p' "$T/rbind.out" | head -n 1)
    check "remote bind of a .glb succeeds and names its binding" test -n "$bid"
    "$CB" --server "$URL" deform --binding "$bid" "$T/shear.obj" -o "$T/rout.glb" -q 2>"$T/err"
    check "remote deform answers a .glb" test $? -eq 0
    "$CB" bind "$T/scene.glb" "$T/cage.obj" --engine cpu --dtype f64 -o "$T/lw.npy" -q &&
        "$CB" deform "$T/scene.glb" "$T/lw.npy" "$T/shear.obj" --engine cpu -o "$T/lout.glb" -q
    check "the server's .glb: the floor moved as locally, the sheet's bytes as uploaded" "$P" -c "
import sys; sys.path.insert(0, '$T'); from glb import *
a, abin = glb('$T/scene.glb'); r, rbin = glb('$T/rout.glb'); l, lbin = glb('$T/lout.glb')
at = a['bufferViews'][4]['byteOffset']
p, q = floats(rbin, at, 12), floats(lbin, at, 12)
assert max(abs(x - y) for x, y in zip(p, q)) < 1e-6, (p, q)
assert floats(abin, at, 12) != p
assert rbin[:at] == abin[:at] and rbin[at + 48:] == abin[at + 48:]
assert r['accessors'][4]['min'] == l['accessors'][4]['min']"
else
    fail "the daemon starts" "$(cat "$T/daemon.log")"
fi

echo "1..$n"
[ "$failed" -eq 0 ]
