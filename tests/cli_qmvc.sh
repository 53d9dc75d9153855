#!/usr/bin/env bash
# Quad cages end to end: check reports quad planarity and warns on a bent
# quad, bind --method qmvc writes weights whose sidecar keeps the quads and
# names the triangulation rule, deform reproduces the rest pose through
# W V', and a server binds qmvc too. Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_qmvc.sh BUILD_DIR}
CB="$BUILD/cagebind"
PY=/usr/bin/python3
T=$(mktemp -d)
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$T"; }
trap cleanup EXIT
n=0
ok()   { n=$((n+1)); echo "ok $n - $*"; }
fail() { n=$((n+1)); echo "not ok $n - $*"; }
check() { local d=$1; shift; if "$@"; then ok "$d"; else fail "$d"; fi; }

# A box of quads, the corner (1, 1, 1) raised by LIFT.
box() {
    printf 'v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 %s\nv 0 1 1\n' "$1"
    printf 'f 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 3 4 8 7\nf 1 5 8 4\nf 2 3 7 6\n'
}
box 1.1 >"$T/cage.obj"
box 1.4 >"$T/bent.obj"
$PY -c "
import random
random.seed(4)
with open('$T/m.obj', 'w') as f:
    for i in range(300):
        f.write('v %.6f %.6f %.6f\n' % tuple(random.uniform(0.05, 0.95) for _ in range(3)))
    f.write('f 1 2 3\n')
"

"$CB" check "$T/cage.obj" >"$T/c.out" 2>"$T/c.err"
check "check of a slightly bent quad cage exits 0 without a warning" \
    sh -c "[ $? = 0 ] && grep -q 'quads            6 (least planar: face 2' '$T/c.out' && ! grep -q warning '$T/c.err'"
"$CB" check "$T/bent.obj" >"$T/b.out" 2>"$T/b.err"
check "check warns about a strongly non-planar quad, naming the file and the face" \
    sh -c "[ $? = 0 ] && grep -q 'bent.obj: warning: 1 of 6 quads are strongly non-planar (face 2' '$T/b.err'"
"$CB" check "$T/bent.obj" --json >"$T/b.json" 2>/dev/null
check "check --json has the planarity fields" $PY -c "
import json; r = json.load(open('$T/b.json'))
assert r['quads'] == 6 and r['nonplanar_quads'] == 1 and r['quad_planarity_face'] == 2, r
assert 0.05 < r['quad_planarity_max'] < 0.2, r"

"$CB" bind "$T/m.obj" "$T/bent.obj" --method qmvc --precision fp64 --dtype f64 -o "$T/q.npy" >"$T/q.out" 2>&1
check "bind --method qmvc succeeds" test $? -eq 0
check "the qmvc sidecar keeps the quads, the rule and the method" $PY -c "
import json; s = json.load(open('$T/q.json'))
assert s['method'] == 'qmvc' and s['engine'] in ('cpu-fp64', 'opencl-fp64'), s['engine']
assert s['cage']['faces'][1] == [4, 5, 6, 7], s['cage']['faces']
assert len(s['cage']['faces']) == 6 and len(s['cage']['triangles']) == 12
assert s['cage']['triangulation'] == 'quad-shorter-diagonal,fan-convex,ear-clip'"
check "qmvc weights are affine (rows sum to 1, reproduce the points)" $PY -c "
import numpy as np
W = np.load('$T/q.npy')
V = np.array([[float(t) for t in l.split()[1:]] for l in open('$T/bent.obj') if l.startswith('v ')])
P = np.array([[float(t) for t in l.split()[1:]] for l in open('$T/m.obj') if l.startswith('v ')])
assert W.shape == (300, 8), W.shape
assert abs(W.sum(1) - 1).max() < 1e-10
assert abs(W @ V - P).max() < 1e-10"
"$CB" bind "$T/m.obj" "$T/bent.obj" --method mvc --precision fp64 --dtype f64 --engine cpu -o "$T/m.npy" >/dev/null 2>&1
check "qmvc and mvc differ on a bent quad cage" $PY -c "
import numpy as np
assert abs(np.load('$T/q.npy') - np.load('$T/m.npy')).max() > 1e-4"
"$CB" deform "$T/m.obj" "$T/q.npy" "$T/bent.obj" -o "$T/d.npy" >/dev/null 2>&1
check "deform with the rest cage reproduces the points (W V')" $PY -c "
import numpy as np
P = np.array([[float(t) for t in l.split()[1:]] for l in open('$T/m.obj') if l.startswith('v ')])
assert abs(np.load('$T/d.npy') - P).max() < 1e-9"
"$CB" bind "$T/m.obj" "$T/bent.obj" --method qmvc --resolution 16 2>"$T/e"
check "a parameter of another method is refused for qmvc" \
    sh -c "[ $? = 2 ] && grep -q -- '--resolution needs --method harmonic' '$T/e'"

"$BUILD/cagebindd" --listen 127.0.0.1:0 --data-dir "$T/data" --workers 1 --engine cpu >"$T/out" 2>"$T/log" &
pid=$!
URL=""
for _ in $(seq 1 100); do
    URL=$(sed -n 's/^listening on //p' "$T/out")
    [ -n "$URL" ] && break
    sleep 0.1
done
check "cagebindd starts" test -n "$URL"
"$CB" --server "$URL" bind "$T/m.obj" "$T/bent.obj" --method qmvc --dtype f64 -o "$T/r.npy" --json >"$T/r.out" 2>"$T/r.err"
check "a remote qmvc bind succeeds" test $? -eq 0
check "the server's binding names the triangulation rule and its qmvc weights match local ones to fp32" $PY -c "
import json, numpy as np
b = json.load(open('$T/r.out'))
assert b['method'] == 'qmvc' and b['triangulation'] == 'quad-shorter-diagonal,fan-convex,ear-clip', b
assert abs(np.load('$T/r.npy') - np.load('$T/q.npy')).max() < 1e-6"
echo "1..$n"
