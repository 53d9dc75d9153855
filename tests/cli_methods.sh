#!/usr/bin/env bash
# The command line's harmonic and interior-distance MVC binds, sparse output
# and the method-specific flags. Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_methods.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"

# A U-shaped cage (two legs joined at the top) and points inside it.
python3 - "$T/u.obj" <<'PY'
# Boundary of unit voxels: legs x=0 and x=2 (y=0..2), bridge y=3; each
# outer square is a quad, counter-clockwise seen from outside.
import sys
cells = {(x, y, 0) for y in range(4) for x in range(3) if y == 3 or x != 1}
faces_of = [((-1, 0, 0), [(0, 0, 0), (0, 0, 1), (0, 1, 1), (0, 1, 0)]),
            ((1, 0, 0), [(1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)]),
            ((0, -1, 0), [(0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)]),
            ((0, 1, 0), [(0, 1, 0), (0, 1, 1), (1, 1, 1), (1, 1, 0)]),
            ((0, 0, -1), [(0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 0, 0)]),
            ((0, 0, 1), [(0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)])]
verts, faces = {}, []
for c in sorted(cells):
    for d, quad in faces_of:
        if (c[0] + d[0], c[1] + d[1], c[2] + d[2]) in cells: continue
        faces.append([verts.setdefault((c[0] + o[0], c[1] + o[1], c[2] + o[2]), len(verts)) for o in quad])
with open(sys.argv[1], 'w') as f:
    for p in sorted(verts, key=verts.get): f.write('v %d %d %d\n' % p)
    for q in faces: f.write('f %d %d %d %d\n' % tuple(k + 1 for k in q))
PY
"$CB" check "$T/u.obj" >/dev/null 2>"$T/err"
check "the U cage is a valid cage" test $? -eq 0
{
    for y in 0.5 1.5 2.5; do for z in 0.25 0.75; do
        echo "v 0.5 $y $z"; echo "v 2.5 $y $z"
    done; done
    echo "v 1.5 3.5 0.5"
} >"$T/pts.obj"

"$CB" bind "$T/pts.obj" "$T/u.obj" --method harmonic --resolution 32 --engine cpu --dtype f64 -o "$T/hd.npy" --json >"$T/hd.json" 2>"$T/err"
check "bind harmonic with the defaults succeeds" test $? -eq 0
py "harmonic with the defaults reproduces the rest pose to round-off, with small negative weights at most" "
import json, numpy as np
w = np.load('$T/hd.npy')
V = np.array([l.split()[1:] for l in open('$T/u.obj') if l.startswith('v ')], float)
P = np.array([l.split()[1:] for l in open('$T/pts.obj') if l.startswith('v ')], float)
assert np.abs(w @ V - P).max() < 1e-12, np.abs(w @ V - P).max()
assert abs(w.sum(1) - 1).max() < 1e-12 and w.min() > -1e-3, w.min()
q = json.load(open('$T/hd.json'))['quality']; assert q['min_weight'] == w.min(), q
"
"$CB" bind "$T/pts.obj" "$T/u.obj" --method harmonic --resolution 32 --boundary hat --correction none --engine cpu --dtype f64 -o "$T/h.npy" --json >"$T/hr.json" 2>"$T/err"
check "bind harmonic succeeds" test $? -eq 0
py "harmonic weights with hat values and no correction sum to one, are non-negative, and the sidecar records the grid parameters" "
import json, numpy as np
w = np.load('$T/h.npy'); assert w.shape[0] == 13, w.shape
assert abs(w.sum(1) - 1).max() < 1e-12 and w.min() > -1e-6, (w.sum(1), w.min())
r = json.load(open('$T/hr.json')); assert r['harmonic']['residual'] <= 1e-6, r['harmonic']
m = json.load(open('$T/h.npy'[:-4] + '.json')); assert m['params']['resolution'] == 32, m['params']
"
py "harmonic: a vertex at the bottom of the left leg has almost no weight at the bottom of the right leg" "
import numpy as np
w = np.load('$T/h.npy')
V = np.array([l.split()[1:] for l in open('$T/u.obj') if l.startswith('v ')], float)
v0 = int(np.where((V == [0, 0, 0]).all(1))[0][0])
# point 1 is (2.5, 0.5, 0.25), at the bottom of the right leg; v0 is the bottom corner of the left leg.
assert w[1, v0] < 1e-2, w[1, v0]
"
"$CB" bind "$T/pts.obj" "$T/u.obj" --method imvc --dtype f64 -o "$T/i.npy" --json >"$T/ir.json" 2>"$T/err"
check "bind imvc succeeds" test $? -eq 0
py "imvc with the exact correction keeps partition of unity and linear precision" "
import json
r = json.load(open('$T/ir.json'))
assert r['pou_max'] < 1e-9 and r['err_max_rel'] < 1e-9, r
assert r['imvc']['err_before_max'] > 1e-6, r['imvc']
"
"$CB" bind "$T/pts.obj" "$T/u.obj" --method imvc --correction thesis --json >"$T/t.json" 2>"$T/err"
py "imvc with the thesis's correction does not sum to one" "
import json; r = json.load(open('$T/t.json')); assert r['pou_max'] > 1e-3, r
"
"$CB" bind "$T/pts.obj" "$T/u.obj" --method harmonic --resolution 32 --sparse 0.01 -o "$T/h.npz" >/dev/null 2>"$T/err"
check "bind --sparse writes a CSR .npz" test $? -eq 0
py "numpy reads the CSR arrays with consistent shapes" "
import numpy as np
z = np.load('$T/h.npz')
assert z['format'].item() in (b'csr', 'csr'), z['format']
assert z['shape'][0] == 13 and z['indptr'].shape == (14,) and z['indptr'][-1] == z['data'].shape[0]
assert (abs(z['data']) >= 0.01).all()
"
"$CB" bind "$T/pts.obj" "$T/u.obj" --method harmonic --resolution 8 2>"$T/err"
check "a resolution outside 16..256 is a usage error" test $? -eq 2
"$CB" bind "$T/pts.obj" "$T/u.obj" --method mvc --resolution 32 2>"$T/err"
check "--resolution with mvc is a usage error" test $? -eq 2
"$CB" bind "$T/pts.obj" "$T/u.obj" --method harmonic --solver newton 2>"$T/err"
check "an unknown solver is a usage error" test $? -eq 2
"$CB" bind "$T/pts.obj" "$T/u.obj" --method green --sparse 0.01 -o "$T/g.npz" 2>"$T/err"
check "--sparse refuses Green weights" test $? -eq 2
