#!/usr/bin/env bash
# The command line's help and method flags come from the method registry:
# every command's usage, every method's parameters, a flag for the wrong
# method refused, the sidecar's params and the --json report's fields.
# Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_registry.sh BUILD_DIR}
CB="$BUILD/cagebind"
T=$(mktemp -d)
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null && wait "$pid" 2>/dev/null; rm -rf "$T"; }
trap cleanup EXIT
n=0
ok()   { n=$((n+1)); echo "ok $n - $*"; }
fail() { n=$((n+1)); echo "not ok $n - $*"; }
check() { local d=$1; shift; if "$@"; then ok "$d"; else fail "$d"; fi; }

"$CB" --help >"$T/help" 2>&1
check "--help exits 0" test $? -eq 0
missing=""
for w in check bind deform measure devices version help mvc green harmonic imvc \
         --tol-rel --sparse --resolution --tolerance --solver --boundary --correction --distance \
         "16..256" "\[1e-12, 0.1\]" "(0, 1)" "multigrid, cg, jacobi" "exact, thesis, none"; do
    grep -q -- "$w" "$T/help" || missing="$missing $w"
done
check "the top-level help lists every command, method and parameter${missing:+ (missing:$missing)}" test -z "$missing"

# Every flag of the registry's table is in the help, and so is everything
# else a user needs: the remote-only commands, the output options, the
# server's environment variable.
src=$(cd "$(dirname "$0")/.." && pwd)
missing=""
for w in $(grep -o '"--[a-z-]*"' "$src/lib/methods/methods.c" | tr -d '"' | sort -u) \
         jobs cancel --quiet --json --dtype --sidecar "--binding ID" CAGEBIND_SERVER .npz; do
    grep -q -- "$w" "$T/help" || missing="$missing $w"
done
check "the help lists every registry flag, jobs, cancel, --quiet, --sparse's .npz, deform --binding and CAGEBIND_SERVER${missing:+ (missing:$missing)}" test -z "$missing"

for c in check bind deform measure devices jobs cancel version help; do
    for h in --help -h; do
        "$CB" $c $h >"$T/c" 2>"$T/err"
        rc=$?
        check "$c $h exits 0 and prints its usage" sh -c "[ $rc = 0 ] && grep -q '^  $c' '$T/c' && [ ! -s '$T/err' ]"
    done
done
for c in jobs cancel; do
    env -u CAGEBIND_SERVER "$CB" $c >"$T/c" 2>"$T/err"
    rc=$?
    check "$c without a server is a usage error asking for --server or CAGEBIND_SERVER" \
        sh -c "[ $rc = 2 ] && grep -q -- '--server URL' '$T/err' && grep -q CAGEBIND_SERVER '$T/err' && ! grep -q 'unknown command' '$T/err'"
done
"$CB" bind x y --method harmonic --help >"$T/c" 2>&1
rc=$?
check "bind --help among other arguments prints bind's usage with the parameters" \
    sh -c "[ $rc = 0 ] && grep -q -- '--resolution' '$T/c' && ! grep -q '^  check' '$T/c'"
"$CB" help harmonic >/dev/null 2>&1
check "help of an unknown command is a usage error" test $? -eq 2
"$CB" nope --help >/dev/null 2>&1
check "an unknown command with --help is a usage error" test $? -eq 2

printf 'v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\nf 1 4 3 2\nf 5 6 7 8\nf 1 2 6 5\nf 2 3 7 6\nf 3 4 8 7\nf 4 1 5 8\n' >"$T/cage.obj"
printf 'v 0.5 0 0\nv -0.5 0 0\nv 0 0.5 0\nv 0 -0.3 0.2\nv 0.1 0 0.5\nv 0 0.2 -0.5\nf 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\n' >"$T/m.obj"

for bad in "--method mvc --resolution 32" "--method green --distance edges" "--method imvc --tol-rel 1e-9" \
           "--method green --sparse 0.1" "--method harmonic --tolerance 0.5" "--method mvc --tol-rel 1" \
           "--method harmonic --resolution 32.5" "--method imvc --correction exact --distance geodesic"; do
    "$CB" bind "$T/m.obj" "$T/cage.obj" $bad --engine cpu -q 2>"$T/err"
    rc=$?
    check "bind $bad is a usage error naming the flag" \
        sh -c "[ $rc = 2 ] && grep -q -- '--' '$T/err'"
done

"$CB" bind "$T/m.obj" "$T/cage.obj" --method mvc --tol-rel 1e-9 --engine cpu --dtype f64 -o "$T/w.npy" -q
check "bind --tol-rel succeeds" test $? -eq 0
check "the sidecar records a given tol_rel" python3 -c "
import json; m = json.load(open('$T/w.json')); assert m['params'] == {'tol_rel': 1e-9}, m['params']"
"$CB" bind "$T/m.obj" "$T/cage.obj" --method green --engine cpu -o "$T/g.npy" -q
check "the sidecar of a default mvc/green bind has empty params" python3 -c "
import json; m = json.load(open('$T/g.json')); assert m['params'] == {}, m['params']"
"$CB" bind "$T/m.obj" "$T/cage.obj" --method harmonic --resolution 16 --solver jacobi --engine cpu -o "$T/h.npy" --json >"$T/h.out"
check "the harmonic sidecar holds every parameter in table order, the --json report every field" python3 -c "
import json
m = json.load(open('$T/h.json'))
assert list(m['params'].items()) == [('resolution', 16), ('tolerance', 1e-6), ('solver', 'jacobi'),
                                     ('boundary', 'subcell'), ('correction', 'exact')], m['params']
r = json.load(open('$T/h.out'))['harmonic']
for k in ('thesis_stop_iteration', 'thesis_stop_residual', 'threads', 'grid', 'seconds'):
    assert k in r, k
"
"$CB" bind "$T/m.obj" "$T/cage.obj" --method imvc --distance surface --engine cpu --json >"$T/i.out"
check "the imvc --json report has surface_points" python3 -c "
import json; r = json.load(open('$T/i.out'))['imvc']; assert 'surface_points' in r, r"

# Remote mode builds its params from the registry too: the given ones only
# (the server fills the defaults), a flag of another method refused here.
"$BUILD/cagebindd" --listen 127.0.0.1:0 --data-dir "$T/data" --workers 1 --engine cpu >"$T/out" 2>"$T/log" &
pid=$!
URL=""
for _ in $(seq 1 100); do
    URL=$(sed -n 's/^listening on //p' "$T/out")
    [ -n "$URL" ] && break
    sleep 0.1
done
check "cagebindd starts" test -n "$URL"
"$CB" --server "$URL" bind "$T/m.obj" "$T/cage.obj" --method harmonic --resolution 16 --solver cg --json >"$T/r.out" 2>"$T/err"
check "remote harmonic bind with flags succeeds" test $? -eq 0
check "the server stored the flags' values with the defaults filled in" python3 -c "
import json; p = json.load(open('$T/r.out'))['params']
assert p == {'resolution': 16, 'solver': 'cg', 'tolerance': 1e-6, 'boundary': 'subcell', 'correction': 'exact'}, p"
"$CB" --server "$URL" bind "$T/m.obj" "$T/cage.obj" --method mvc --resolution 16 2>"$T/err"
check "remote: a flag of another method is a usage error" test $? -eq 2
"$CB" --server "$URL" bind "$T/m.obj" "$T/cage.obj" --method harmonic --tolerance 1 2>"$T/err"
check "remote: a value out of range is a usage error" test $? -eq 2
"$CB" --server "$URL" bind --help >"$T/c" 2>&1
check "remote: bind --help prints the usage" sh -c "[ $? = 0 ] && grep -q -- '--resolution' '$T/c'"
