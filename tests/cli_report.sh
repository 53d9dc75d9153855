#!/usr/bin/env bash
# `cagebind report` writes one HTML page that holds everything it shows: the
# numbers of its tables are those of `cagebind measure --json` on the same
# deformation (made with `cagebind deform`), of the sidecars' quality
# reports and of the distances between the deformed files; nothing is
# fetched from elsewhere; file names are escaped; a big model is drawn
# simplified and says so; bad inputs are refused with the file named.
# The page is read back with Python's standard library. Prints TAP lines.
set -u
BUILD=${1:?usage: cli_report.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"
PY3=/usr/bin/python3

cube_cage "$T/cage.obj"
# The cage bent: its upper half stretched along x and sheared in z, and the
# whole cage stretched along y.
awk '/^v /{x=$2; y=$3; z=$4; if (y > 0) {x *= 1.4; z += 0.6 * x}
    printf "v %.17g %.17g %.17g\n", x, 1.2 * y, z; next} {print}' "$T/cage.obj" >"$T/bent.obj"
# ellipsoid STACKS SLICES: a closed ellipsoid inside the cage, quads between
# two triangle fans.
ellipsoid() {
    awk -v S="$1" -v L="$2" 'BEGIN {
        pi = atan2(0, -1); r = 0.7
        printf "v 0 %.9f 0\n", r
        for (i = 1; i < S; i++) for (j = 0; j < L; j++) {
            t = pi * i / S; p = 2 * pi * j / L
            printf "v %.9f %.9f %.9f\n", 1.1 * r * sin(t) * cos(p), r * cos(t), 0.8 * r * sin(t) * sin(p)
        }
        printf "v 0 %.9f 0\n", -r
        for (j = 0; j < L; j++) printf "f 1 %d %d\n", 2 + (j + 1) % L, 2 + j
        for (i = 0; i < S - 2; i++) for (j = 0; j < L; j++) {
            a = 2 + i * L + j; b = 2 + i * L + (j + 1) % L
            printf "f %d %d %d %d\n", a, b, b + L, a + L
        }
        s = 2 + (S - 1) * L
        for (j = 0; j < L; j++) printf "f %d %d %d\n", s, 2 + (S - 2) * L + j, 2 + (S - 2) * L + (j + 1) % L
    }'
}
ellipsoid 14 20 >"$T/m.obj"

# The CPU engine throughout: the figures compared below do not depend on a
# device.
{
    "$CB" bind "$T/m.obj" "$T/cage.obj" --method mvc --engine cpu --dtype f64 -o "$T/mvc.npy" -q &&
        "$CB" bind "$T/m.obj" "$T/cage.obj" --method green --engine cpu -o "$T/green.npy" -q &&
        "$CB" bind "$T/m.obj" "$T/cage.obj" --method harmonic --engine cpu --resolution 16 \
            -o "$T/harm.npy" -q &&
        "$CB" bind "$T/m.obj" "$T/cage.obj" --method mvc --engine cpu --sparse 0.02 -o "$T/sp.npz" -q
} 2>"$T/err"
check_diag() { cat "$T/err"; }
check "bind mvc, green, harmonic and sparse mvc" test $? -eq 0

W=("$T/mvc.npy" "$T/green.npy" "$T/harm.npy" "$T/sp.npz")
"$CB" report "$T/m.obj" --cage "$T/cage.obj" --deformed "$T/bent.obj" --weights "${W[0]}" \
    --weights "${W[1]}" -w "${W[2]}" --weights="${W[3]}" -o "$T/r.html" >"$T/out" 2>"$T/err"
check "the report of four weight files is written" test $? -eq 0 -a -s "$T/r.html"
check "it says what it wrote" grep -q "report of 4 weight files on 262 vertices -> $T/r.html" "$T/out"
check "and warns of nothing" test ! -s "$T/err"

ok_deform=1
for k in 0 1 2 3; do
    "$CB" deform "$T/m.obj" "${W[$k]}" "$T/bent.obj" --engine cpu -o "$T/d$k.obj" -q &&
        "$CB" measure "$T/m.obj" "$T/d$k.obj" --json >"$T/m$k.json" || ok_deform=0
done
check "deform and measure each run the way a user would" test $ok_deform -eq 1

# The page's cells as {table: {row: {key: value}}}, and its figures.
cat >"$T/page.py" <<'EOF'
import html.parser, json, sys

class Page(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables, self.table, self.row = {}, None, None
        self.hists, self.views, self.captions, self.cap = {}, [], [], None
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == 'table':
            self.table = self.tables.setdefault(a.get('class'), {})
        elif tag == 'tr' and self.table is not None:
            key = a.get('data-run', a.get('data-pair'))
            self.row = self.table.setdefault(key, {}) if key is not None else {}
        elif tag == 'td' and 'data-k' in a:
            self.row[a['data-k']] = float(a['data-v'])
        elif tag == 'svg' and 'data-hist' in a:
            self.hist = self.hists.setdefault(a['data-hist'], {'lo': a['data-lo'], 'hi': a['data-hi'],
                                                              'series': {}})
        elif tag == 'path' and 'data-counts' in a:
            self.hist['series'][a['data-run']] = [int(c) for c in a['data-counts'].split()]
        elif tag == 'svg' and 'data-view' in a:
            self.views.append((a['data-view'], int(a['data-triangles'])))
        elif tag == 'figcaption':
            self.cap = ''
    def handle_endtag(self, tag):
        if tag == 'table':
            self.table = None
        if tag == 'figcaption':
            self.captions.append(self.cap)
            self.cap = None
    def handle_data(self, d):
        if self.cap is not None:
            self.cap += d

def read(path):
    p = Page()
    p.feed(open(path, encoding='utf-8').read())
    return p

def near(a, b, rel=1e-10):
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-300)

def obj_verts(path):
    return [[float(x) for x in l.split()[1:4]] for l in open(path) if l.startswith('v ')]

def obj_tris(path):
    tris = []
    for l in open(path):
        if l.startswith('f '):
            f = [int(x.split('/')[0]) - 1 for x in l.split()[1:]]
            tris += [(f[0], f[i], f[i + 1]) for i in range(1, len(f) - 1)]
    return tris
EOF

check_diag() { cat "$T/why" 2>/dev/null; }
"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys
sys.path.insert(0, sys.argv[1])
from page import *
T = sys.argv[1]
p = read(T + '/r.html')
rows = p.tables['measures']
for run, cells in p.tables['curvature'].items():
    rows.setdefault(run, {}).update(cells)
bad = []
def get(j, key):
    for part in key.split('.'):
        j = j[part]
    return j
for k in range(4):
    m = json.load(open('%s/m%d.json' % (T, k)))
    for key, v in rows[str(k)].items():
        if key.startswith('tri_area_ratio'):
            continue
        if not near(v, get(m, key)):
            bad.append((k, key, v, get(m, key)))
    # every figure measure prints for B is in the table
    for key in ('b.area', 'b.volume', 'area_ratio', 'volume_ratio', 'b.gauss_abs_mean',
                'b.dihedral_cos_mean', 'gauss_change.mean', 'gauss_change.max',
                'dihedral_cos_change.mean', 'dihedral_cos_change.max'):
        if key not in rows[str(k)]:
            bad.append((k, key, 'missing'))
    for key, v in rows['rest'].items():
        if not near(v, get(m, key)):
            bad.append(('rest', key, v, get(m, key)))
print(bad)
sys.exit(1 if bad or len(rows) != 5 else 0)
EOF
check "the measures table holds what cagebind measure --json says, run by run and at rest" test $? -eq 0

"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys, math
sys.path.insert(0, sys.argv[1])
from page import *
T = sys.argv[1]
p = read(T + '/r.html')
rest = obj_verts(T + '/m.obj')
tris = obj_tris(T + '/m.obj')
def area(v, t):
    a, b, c = (v[i] for i in t)
    u = [b[i] - a[i] for i in range(3)]
    w = [c[i] - a[i] for i in range(3)]
    n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
    return 0.5 * math.sqrt(sum(x * x for x in n))
bad = []
for k in range(4):
    d = obj_verts('%s/d%d.obj' % (T, k))
    r = [area(d, t) / area(rest, t) for t in tris]
    row = p.tables['measures'][str(k)]
    if not (near(row['tri_area_ratio.min'], min(r), 1e-9) and near(row['tri_area_ratio.max'], max(r), 1e-9)):
        bad.append((k, row['tri_area_ratio.min'], min(r), row['tri_area_ratio.max'], max(r)))
print(bad)
sys.exit(1 if bad else 0)
EOF
check "the extreme triangle area ratios are those of the deformed files" test $? -eq 0

"$PY3" - "$T" "${W[@]}" <<'EOF' >"$T/why" 2>&1
import sys
sys.path.insert(0, sys.argv[1])
from page import *
T, W = sys.argv[1], sys.argv[2:]
p = read(T + '/r.html')
bad = []
for k, w in enumerate(W):
    side = w[:-4] + '.json' if w.endswith('.npy') else w + '.json'
    q = json.load(open(side))['quality']
    row = p.tables['quality'][str(k)]
    keys = ('pou_max', 'err_max_rel', 'err_mean_rel', 'min_weight', 'neg_share', 'neg_mass_max',
            'outside', 'on')
    for key in keys:
        if key not in row or not near(row[key], q[key], 1e-9):
            bad.append((k, key, row.get(key), q[key]))
print(bad)
sys.exit(1 if bad or len(p.tables['quality']) != 4 else 0)
EOF
check "the quality table holds each sidecar's quality report (partition of unity, precision, negativity)" test $? -eq 0

"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys, math
sys.path.insert(0, sys.argv[1])
from page import *
T = sys.argv[1]
p = read(T + '/r.html')
rest = obj_verts(T + '/m.obj')
diag = math.sqrt(sum((max(v[i] for v in rest) - min(v[i] for v in rest)) ** 2 for i in range(3)))
d = [obj_verts('%s/d%d.obj' % (T, k)) for k in range(4)]
bad = []
for i in range(4):
    for j in range(i + 1, 4):
        dist = [math.dist(a, b) for a, b in zip(d[i], d[j])]
        row = p.tables['differences']['%d-%d' % (i, j)]
        want = {'mean_rel': sum(dist) / len(dist) / diag, 'max_rel': max(dist) / diag, 'max': max(dist)}
        for key, v in want.items():
            if not near(row[key], v, 1e-9):
                bad.append((i, j, key, row[key], v))
print(bad)
sys.exit(1 if bad or len(p.tables['differences']) != 6 else 0)
EOF
check "the differences table holds the per-vertex distances between every pair of deformed files" test $? -eq 0

"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys
sys.path.insert(0, sys.argv[1])
from page import *
T = sys.argv[1]
p = read(T + '/r.html')
m = json.load(open(T + '/m0.json'))
nv, nt = m['a']['vertices'], m['a']['triangles']
ne = sum(m['a']['dihedral_cos_histogram']['counts'])
want = {'gauss': (nv, ['-1', '0', '1', '2', '3']), 'dihedral_cos': (ne, ['-1', '0', '1', '2', '3']),
        'tri_area_ratio': (nt, ['0', '1', '2', '3'])}
bad = []
for key, (n, runs) in want.items():
    h = p.hists.get(key)
    if not h or sorted(h['series']) != runs:
        bad.append((key, 'series', h and sorted(h['series'])))
        continue
    if not float(h['lo']) < float(h['hi']):
        bad.append((key, 'range', h['lo'], h['hi']))
    for run, c in h['series'].items():
        if len(c) != 24 or sum(c) != n:
            bad.append((key, run, len(c), sum(c), n))
print(bad)
sys.exit(1 if bad else 0)
EOF
check "each histogram has one series per run and the rest pose, over one range, counting every element" \
    test $? -eq 0

# The histograms recomputed from the files: angle defects, dihedral cosines
# and triangle area ratios of the rest pose and of each deformed file, the
# shared range as the 0.5th and 99.5th percentiles of all of them pooled,
# and each series' counts in 24 bins over that range.
"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys, math
sys.path.insert(0, sys.argv[1])
from page import *
T = sys.argv[1]
p = read(T + '/r.html')
tris = obj_tris(T + '/m.obj')
poses = {'-1': obj_verts(T + '/m.obj')}
for k in range(4):
    poses[str(k)] = obj_verts('%s/d%d.obj' % (T, k))
def sub(a, b): return [a[i] - b[i] for i in range(3)]
def cross(a, b): return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
def dot(a, b): return sum(a[i] * b[i] for i in range(3))
def norm(a): return math.sqrt(dot(a, a))
edges = {}
for t, (a, b, c) in enumerate(tris):
    for e in ((a, b), (b, c), (c, a)):
        edges.setdefault(tuple(sorted(e)), []).append(t)
def measures(v):
    ang = [0.0] * len(v)
    nrm, area = [], []
    for a, b, c in tris:
        n = cross(sub(v[b], v[a]), sub(v[c], v[a]))
        l = norm(n)
        nrm.append([x / l for x in n])
        area.append(0.5 * l)
        for i, j, k in ((a, b, c), (b, c, a), (c, a, b)):
            u, w = sub(v[j], v[i]), sub(v[k], v[i])
            ang[i] += math.atan2(norm(cross(u, w)), dot(u, w))
    gauss = [2 * math.pi - x for x in ang]
    dih = [dot(nrm[ts[0]], nrm[ts[1]]) for ts in edges.values() if len(ts) == 2]
    return gauss, dih, area
m = {run: measures(v) for run, v in poses.items()}
rest_area = m['-1'][2]
vals = {'gauss': {r: x[0] for r, x in m.items()}, 'dihedral_cos': {r: x[1] for r, x in m.items()},
        'tri_area_ratio': {r: [a / b for a, b in zip(x[2], rest_area)] for r, x in m.items() if r != '-1'}}
bad = []
for key, series in vals.items():
    pooled = sorted(x for s in series.values() for x in s)
    n = len(pooled)
    lo, hi = pooled[math.floor(0.005 * (n - 1))], pooled[math.ceil(0.995 * (n - 1))]
    h = p.hists[key]
    plo, phi = float(h['lo']), float(h['hi'])
    if not (near(lo, plo, 1e-9) and near(hi, phi, 1e-9)):
        bad.append((key, 'range', lo, plo, hi, phi))
        continue
    scale = 24 / (phi - plo)
    for run, s in series.items():
        c = [0] * 24
        for x in s:
            c[0 if x <= plo else 23 if x >= phi else min(23, int((x - plo) * scale))] += 1
        diff = sum(abs(a - b) for a, b in zip(c, h['series'][run]))
        # a value within round-off of a bin edge may fall either side
        if diff > 2:
            bad.append((key, run, c, h['series'][run]))
print(bad)
sys.exit(1 if bad else 0)
EOF
check "the histograms count the files' curvature, dihedral cosines and area ratios over the pooled percentile range" \
    test $? -eq 0

"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys
sys.path.insert(0, sys.argv[1])
from page import *
p = read(sys.argv[1] + '/r.html')
v = p.views
ok = len(v) == 15 and [x[0] for x in v[:3]] == ['front', 'side', 'top'] and all(x[1] == 520 for x in v)
print(v)
sys.exit(0 if ok and all('all 520 triangles are drawn' in c for c in p.captions[:5]) else 1)
EOF
check "the rest pose and every run are drawn from front, side and top, every triangle" test $? -eq 0

# Nothing outside the page: no src, no href, no url(), no @import, no scheme.
check "the page refers to nothing outside itself" \
    sh -c "! grep -Eiq '(src|href|action|srcset)=|url\\(|@import|://' '$T/r.html'"
check "the page forbids fetching anything (Content-Security-Policy default-src 'none')" \
    grep -q "http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'" "$T/r.html"

# File names are escaped wherever they appear.
odd="$T/a<&\"'>b"
mkdir -p "$odd"
cp "$T/m.obj" "$odd/m<i>.obj"
cp "$T/mvc.npy" "$odd/w&\"x\".npy" && cp "$T/mvc.json" "$odd/w&\"x\".json"
"$CB" report "$odd/m<i>.obj" --cage "$T/cage.obj" --deformed "$T/bent.obj" \
    --weights "$odd/w&\"x\".npy" -o "$T/odd.html" -q 2>"$T/err"
check "a report of files with <&\"'> in their names is written" test $? -eq 0
check "the names appear escaped, never raw" sh -c "
    grep -qF 'a&lt;&amp;&quot;&#39;&gt;b/m&lt;i&gt;.obj' '$T/odd.html' &&
    grep -qF 'w&amp;&quot;x&quot;.npy' '$T/odd.html' &&
    ! grep -qF '<i>' '$T/odd.html' && ! grep -qF 'w&\"x' '$T/odd.html'"
check "one weight file: no pairs to compare, and the page says so" \
    grep -q "One weight file: nothing to compare" "$T/odd.html"

# A big model is drawn simplified, under the cap, and the caption says how.
ellipsoid 90 120 >"$T/big.obj"
"$CB" bind "$T/big.obj" "$T/cage.obj" --method mvc --engine cpu -o "$T/big.npy" -q 2>"$T/err" &&
    "$CB" report "$T/big.obj" --cage "$T/cage.obj" --deformed "$T/bent.obj" --weights "$T/big.npy" \
        -o "$T/big.html" -q
check "a report of a 21,360-triangle model is written" test $? -eq 0
"$PY3" - "$T" <<'EOF' >"$T/why" 2>&1
import sys, re
sys.path.insert(0, sys.argv[1])
from page import *
p = read(sys.argv[1] + '/big.html')
n = {x[1] for x in p.views}
print(n, p.captions[:1])
ok = len(n) == 1 and 500 < min(n) <= 2000
ok = ok and all(re.search(r'%d of the model.s 21360 triangles are drawn: the mesh is simplified by '
                          r'vertex clustering on a \d+. grid' % min(n), c) for c in p.captions[:2])
sys.exit(0 if ok else 1)
EOF
check "its views draw at most 2000 triangles of a vertex clustering, and the captions say so" test $? -eq 0
check "and the page stays small (under 2 MB)" test "$(wc -c <"$T/big.html")" -lt 2000000

# Bad inputs: refused with exit 2 and the file named; no page is left.
check_diag() { cat "$T/err"; }
refused() { # description, expected message (grep -E), arguments...
    local d=$1 want=$2; shift 2
    rm -f "$T/bad.html"
    "$CB" report "$@" >"$T/out" 2>"$T/err"
    local rc=$?
    if [ $rc -eq 2 ] && grep -qE -- "$want" "$T/err" && [ ! -e "$T/bad.html" ] &&
        [ ! -e "$T/bad.html.tmp" ]; then ok "$d"; else fail "$d" "rc=$rc: $(cat "$T/err")"; fi
}
base=("$T/m.obj" --cage "$T/cage.obj" --deformed "$T/bent.obj")
refused "no --weights" "at least one --weights" "${base[@]}" -o "$T/bad.html"
refused "no --cage" "needs --cage" "$T/m.obj" --deformed "$T/bent.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "no --deformed" "needs --deformed" "$T/m.obj" --cage "$T/cage.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "no -o" "needs -o" "${base[@]}" --weights "${W[0]}"
refused "two meshes" "one MESH" "${base[@]}" "$T/m.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "--weights without a value" "--weights needs a value" "${base[@]}" -o "$T/bad.html" --weights
refused "nine weight files" "at most 8 weight files" "${base[@]}" -o "$T/bad.html" \
    -w "${W[0]}" -w "${W[0]}" -w "${W[0]}" -w "${W[0]}" -w "${W[0]}" -w "${W[0]}" -w "${W[0]}" \
    -w "${W[0]}" -w "${W[0]}"
refused "weights of another mesh (rows)" "big.npy: the weights are for 10682 points, but the mesh has 262 vertices" \
    "${base[@]}" --weights "$T/big.npy" -o "$T/bad.html"
cp "$T/green.npy" "$T/swap.npy" && cp "$T/mvc.json" "$T/swap.json"
refused "a weight file whose columns are not its sidecar's" \
    "swap.npy: weights of shape \(262, 20\) do not match their sidecar .*swap.json \(262 points, 8 columns\)" \
    "${base[@]}" --weights "$T/swap.npy" -o "$T/bad.html"
printf '%s\n' 'v 0 0 0' 'v 1 0 0' 'v 0 1 0' 'v 0 0 1' 'f 1 3 2' 'f 1 2 4' 'f 1 4 3' 'f 2 3 4' >"$T/tet.obj"
refused "a cage of another vertex count" "mvc.npy: the weights were bound on a cage of 8 vertices .* but .*tet.obj has 4" \
    "$T/m.obj" --cage "$T/tet.obj" --deformed "$T/tet.obj" --weights "${W[0]}" -o "$T/bad.html"
scale_obj "$T/cage.obj" "$T/cage2.obj" 1.01 0 0 0
refused "a cage moved since the bind" "mvc.npy: the cage's vertex 1 is not where it was" \
    "$T/m.obj" --cage "$T/cage2.obj" --deformed "$T/bent.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "a deformed cage of another vertex count" "tet.obj: deformed cage has 4 vertices, the cage has 8" \
    "$T/m.obj" --cage "$T/cage.obj" --deformed "$T/tet.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "a deformed cage .npy of the wrong shape" "mvc.npy: expected shape \(8, 3\)" \
    "$T/m.obj" --cage "$T/cage.obj" --deformed "$T/mvc.npy" --weights "${W[0]}" -o "$T/bad.html"
{ head -n 5 "$T/m.obj"; echo 'f 1 2 999'; } >"$T/broken.obj"
refused "a broken mesh, with its file and line" "broken.obj:6: .*999" \
    "$T/broken.obj" --cage "$T/cage.obj" --deformed "$T/bent.obj" --weights "${W[0]}" -o "$T/bad.html"
printf 'v 1 2\n' >"$T/short.obj"
refused "a broken cage, with its file and line" "short.obj:1: vertex has 2 coordinates" \
    "$T/m.obj" --cage "$T/short.obj" --deformed "$T/bent.obj" --weights "${W[0]}" -o "$T/bad.html"
refused "a broken deformed cage, with its file and line" "short.obj:1: vertex has 2 coordinates" \
    "$T/m.obj" --cage "$T/cage.obj" --deformed "$T/short.obj" --weights "${W[0]}" -o "$T/bad.html"
cp "$T/mvc.npy" "$T/half.npy" && head -c 300 "$T/mvc.json" >"$T/half.json"
refused "a truncated sidecar, with its file and line" "half.json:[0-9]+: sidecar:" \
    "${base[@]}" --weights "$T/half.npy" -o "$T/bad.html"
cp "$T/mvc.npy" "$T/lone.npy"
refused "weights without a sidecar" "lone.npy: no sidecar .*lone.json" \
    "${base[@]}" --weights "$T/lone.npy" -o "$T/bad.html"
head -c 200 "$T/mvc.npy" >"$T/cut.npy" && cp "$T/mvc.json" "$T/cut.json"
refused "a truncated weight file, named" "cut.npy" "${base[@]}" --weights "$T/cut.npy" -o "$T/bad.html"
refused "an output in a folder that does not exist" "nowhere/r.html: cannot write" \
    "${base[@]}" --weights "${W[0]}" -o "$T/nowhere/r.html"
refused "an unknown option" "unknown option --colour" "${base[@]}" --weights "${W[0]}" --colour -o "$T/bad.html"

"$CB" report --help >"$T/out"
check "report --help shows its usage" grep -q "report MESH --cage CAGE --deformed DEFORMED_CAGE" "$T/out"

echo "# $n checks, $failed failed"
[ "$failed" -eq 0 ]
