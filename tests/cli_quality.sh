#!/usr/bin/env bash
# The quality report of `cagebind bind` (its text, its --json and the
# sidecar's "quality") is measured on the weights as written: every method
# written as f32, and --sparse weights as thresholded, in f32 and f64. The
# files are read back with Python's standard library (struct, zipfile: no
# numpy needed) and the figures recomputed from them. Prints TAP lines.
set -u
BUILD=${1:?usage: cli_quality.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"

cube_cage "$T/cage.obj"
# Eight points inside the cube, none on a symmetry plane, and a face list.
printf '%s\n' 'v 0.5 0.1 0.05' 'v -0.45 0.02 0.11' 'v 0.07 0.52 -0.03' 'v 0.02 -0.31 0.23' \
    'v 0.13 0.04 0.55' 'v -0.06 0.21 -0.48' 'v 0.71 -0.62 0.33' 'v -0.8 0.77 -0.69' \
    'f 1 3 5' 'f 3 2 5' 'f 2 4 5' 'f 4 1 5' 'f 6 7 8' >"$T/m.obj"

# recompute W.json-path WEIGHTS REPORT.json: recomputes the figures from the
# weight file and compares them with the sidecar's quality and the report.
recompute() {
    python3 - "$@" <<'EOF'
import json, math, struct, sys, zipfile, ast
side_path, wpath, rep_path = sys.argv[1:4]
side = json.load(open(side_path))
rep = json.load(open(rep_path))

def npy(b):
    assert b[:6] == b'\x93NUMPY', 'not a .npy'
    hl = struct.unpack('<H', b[8:10])[0] if b[6] == 1 else struct.unpack('<I', b[8:12])[0]
    off = 10 if b[6] == 1 else 12
    h = ast.literal_eval(b[off:off + hl].decode('latin1'))
    d = h['descr']
    n = 1
    for s in h['shape']:
        n *= s
    sz = {'<f4': 4, '<f8': 8, '<i4': 4, '<i8': 8}[d] if d[1] != 'S' else int(d[2:])
    raw = b[off + hl:off + hl + n * sz]
    if d[1] == 'S':
        return h, raw
    return h, list(struct.unpack('<%d%s' % (n, {'<f4': 'f', '<f8': 'd', '<i4': 'i', '<i8': 'q'}[d]), raw))

verts = side['cage']['vertices']
tris = side['cage']['triangles']
C = len(verts)
if wpath.endswith('.npz'):
    z = zipfile.ZipFile(wpath)
    hd, data = npy(z.read('data.npy'))
    _, ind = npy(z.read('indices.npy'))
    _, ptr = npy(z.read('indptr.npy'))
    _, shape = npy(z.read('shape.npy'))
    want = '<f4' if side['dtype'] == 'float32' else '<f8'
    assert hd['descr'] == want, (hd['descr'], want)
    assert side['sparse']['nnz'] == len(data), (side['sparse'], len(data))
    assert rep['sparse']['nnz'] == len(data), rep['sparse']
    assert rep['sparse']['threshold'] == side['sparse']['threshold']
    rows = []
    for r in range(shape[0]):
        row = [0.0] * shape[1]
        for k in range(ptr[r], ptr[r + 1]):
            row[ind[k]] = data[k]
        rows.append(row)
else:
    h, flat = npy(open(wpath, 'rb').read())
    want = '<f4' if side['dtype'] == 'float32' else '<f8'
    assert h['descr'] == want, (h['descr'], want)
    n, k = h['shape']
    rows = [flat[i * k:(i + 1) * k] for i in range(n)]
pts = []
for line in open(sys.argv[4]):
    if line.startswith('v '):
        pts.append([float(x) for x in line.split()[1:4]])
normals = []
for t in tris:
    a, b, c = (verts[i] for i in t)
    u = [b[i] - a[i] for i in range(3)]
    v = [c[i] - a[i] for i in range(3)]
    nrm = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    l = math.sqrt(sum(x * x for x in nrm))
    normals.append([x / l for x in nrm])
green = side['method'] == 'green'
pou = err_max = err_sum = 0.0
minw = math.inf
for p, row in zip(pts, rows):
    r = [0.0, 0.0, 0.0]
    for i in range(C):
        for a in range(3):
            r[a] += row[i] * verts[i][a]
        minw = min(minw, row[i])
    if green:
        for j in range(len(tris)):
            for a in range(3):
                r[a] += row[C + j] * normals[j][a]
    e = math.sqrt(sum((p[a] - r[a]) ** 2 for a in range(3)))
    err_max = max(err_max, e)
    err_sum += e
    pou = max(pou, abs(sum(row[:C]) - 1))
got = {'pou_max': pou, 'err_max': err_max, 'err_mean': err_sum / len(pts), 'min_weight': minw}
bad = []
for src, q in (('sidecar', side['quality']), ('report', rep)):
    for key, x in got.items():
        y = q[key]
        if not abs(x - y) <= 1e-4 * abs(x) + 1e-13:
            bad.append('%s %s %.17g, file %.17g' % (src, key, y, x))
if bad:
    print('# ' + '; '.join(bad))
    sys.exit(1)
EOF
}

for m in mvc green harmonic imvc; do
    for eng in cpu ""; do
        [ "$m" = harmonic ] && extra="--resolution 16" || extra=""
        "$CB" bind "$T/m.obj" "$T/cage.obj" --method $m $extra ${eng:+--engine $eng} \
            --dtype f32 -o "$T/w.npy" --json >"$T/rep.json" 2>"$T/err"
        rc=$?
        d="$m${eng:+ on the $eng engine} written as f32: the report and the sidecar are the file's figures"
        if [ $rc = 0 ] && recompute "$T/w.json" "$T/w.npy" "$T/rep.json" "$T/m.obj"; then
            ok "$d"
        else
            fail "$d" "$(cat "$T/err")"
        fi
    done
done

for m in mvc harmonic imvc; do
    for dt in f32 f64; do
        [ "$m" = harmonic ] && extra="--resolution 16" || extra=""
        "$CB" bind "$T/m.obj" "$T/cage.obj" --method $m $extra --engine cpu --sparse 0.08 \
            --dtype $dt -o "$T/s.npz" --json >"$T/rep.json" 2>"$T/err"
        rc=$?
        d="$m --sparse as $dt: the report and the sidecar are the sparse file's figures, with threshold and nnz"
        if [ $rc = 0 ] && recompute "$T/s.npz.json" "$T/s.npz" "$T/rep.json" "$T/m.obj"; then
            ok "$d"
        else
            fail "$d" "$(cat "$T/err")"
        fi
    done
done
check "the sidecar of --sparse records the threshold" python3 -c "
import json; s = json.load(open('$T/s.npz.json'))['sparse']; assert s['threshold'] == 0.08, s"

"$CB" bind "$T/m.obj" "$T/cage.obj" --method imvc --engine cpu --dtype f32 -o "$T/w.npy" >"$T/text" 2>&1
check "the text report of an imvc f32 bind shows float rounding in the partition of unity" \
    python3 -c "
import json, re
t = open('$T/text').read()
x = float(re.search(r'max \|sum w - 1\| = (\S+)', t).group(1))
q = json.load(open('$T/w.json'))['quality']['pou_max']
assert x > 1e-10 and abs(x - q) <= 5e-3 * q, (x, q)"  # printed with 3 digits

[ "$failed" -eq 0 ]
