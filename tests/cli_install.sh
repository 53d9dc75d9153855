#!/usr/bin/env bash
# make install into a temporary prefix, as another host would use it: a C
# program (tests/install/lib_check.c) built with pkg-config cagebind against
# the shared library and run with it, the same program linked statically
# (pkg-config --static), the exported symbols, the installed binaries (the
# daemon serving its OpenAPI document from the share directory), a staged
# install (DESTDIR) and make uninstall. Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_install.sh BUILD_DIR}
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/.." && pwd)
. "$here/lib.sh"
BUILD=$(cd "$BUILD" && pwd)
config=$(basename "$BUILD")
CC=${CC:-cc}
# A program using a sanitized library is built with the same sanitizers
# (their runtime must come first).
case "$config" in
    sanitize) san="-fsanitize=address,undefined" ;;
    tsan) san="-fsanitize=thread" ;;
    *) san="" ;;
esac
if ! command -v pkg-config >/dev/null; then
    if [ "${CI:-}" = true ]; then fail "pkg-config is installed (scripts/deps.sh)"; exit 1; fi
    echo "# skip: no pkg-config (scripts/deps.sh installs it)"
    exit 0
fi

minst() { # make install/uninstall with the build's configuration
    make -C "$src" --no-print-directory -s config="$config" BUILD="$BUILD" "$@"
}

P=$T/prefix
minst install PREFIX="$P" >"$T/install.log" 2>&1
check "make install PREFIX=DIR succeeds" test $? -eq 0
version=$(sed -n 's/^#define CB_VERSION "\(.*\)"/\1/p' "$src/lib/include/cagebind.h")
so=libcagebind.so.$version soname=libcagebind.so.${version%%.*}
check "the library is installed as $so with the links $soname and libcagebind.so" \
    test -f "$P/lib/$so" -a "$(readlink "$P/lib/$soname")" = "$so" \
    -a "$(readlink "$P/lib/libcagebind.so")" = "$soname" -a -f "$P/lib/libcagebind.a"
check "the shared library's soname is $soname" \
    grep -q "SONAME.*\[$soname\]" <(readelf -d "$P/lib/$so")
for f in bin/cagebind bin/cagebindd include/cagebind.h lib/pkgconfig/cagebind.pc \
    share/cagebind/openapi.yaml share/man/man1/cagebind.1 share/man/man8/cagebindd.8; do
    check "make install installs $f" test -s "$P/$f"
done
check "the kernels are compiled into the library (no kernel file is installed)" \
    test -z "$(find "$P" -name '*.cl')"

# Exported: the functions the installed header declares, and only those.
"$CC" -E -P -I"$P/include" "$P/include/cagebind.h" | tr '\n' ' ' |
    grep -oE '\bcb_[a-z0-9_]+ *\([^*]' | sed 's/ *(.*//' | sort -u >"$T/declared"
nm -D --defined-only "$P/lib/$so" | awk '{print $3}' | sort >"$T/exported"
check "the header declares functions ($(wc -l <"$T/declared"))" test -s "$T/declared"
check_diag() { diff "$T/declared" "$T/exported" | head -n 5 | tr '\n' ' '; }
check "libcagebind.so exports exactly the cb_ functions of its header" \
    cmp -s "$T/declared" "$T/exported"
check_diag() { :; }

export PKG_CONFIG_PATH="$P/lib/pkgconfig"
check "pkg-config knows cagebind $version" test "$(pkg-config --modversion cagebind)" = "$version"
check "the installed cagebind prints the same version" \
    test "$("$P/bin/cagebind" version)" = "cagebind $version"

# Shared: the program needs only what pkg-config says, and runs on the
# installed library (never the build tree's).
# shellcheck disable=SC2046
"$CC" -std=c11 -Wall -Wextra -Werror $san -o "$T/check_shared" "$here/install/lib_check.c" \
    $(pkg-config --cflags --libs cagebind) -lm 2>"$T/cc.log"
check "a program builds with pkg-config --cflags --libs cagebind" test $? -eq 0
check "the program needs $soname" grep -q "NEEDED.*\[$soname\]" <(readelf -d "$T/check_shared")
# With an OpenCL device, a bind on it too: from the kernel sources in the
# library (no kernel directory, no program cache of an earlier run).
opencl=""
if "$BUILD/cagebind" devices 2>/dev/null | grep -q '^[0-9][0-9]*: '; then opencl=--opencl; fi
# Under ASan the OpenCL run does not check leaks: PoCL's device threads are
# still running at exit, and LeakSanitizer's tracer now and then crashes on
# them ("Tracer caught signal 11"). The CPU run just below checks them.
leaks=""
if [ -n "$san" ] && [ -n "$opencl" ]; then
    leaks="detect_leaks=0"
    (cd "$T" && LD_LIBRARY_PATH="$P/lib" ./check_shared) >"$T/run_cpu.log" 2>&1
    check "the program runs on the installed shared library (CPU, leaks checked)" test $? -eq 0 ||
        tail -n 20 "$T/run_cpu.log" | sed 's/^/# /'
fi
(cd "$T" && LD_LIBRARY_PATH="$P/lib" CAGEBIND_CACHE_DIR="$T/cl-cache" \
    ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}${leaks:-detect_leaks=1}" \
    env -u CAGEBIND_KERNEL_DIR ./check_shared $opencl) >"$T/run_shared.log" 2>&1
rc=$?
[ $rc -eq 0 ] || tail -n 8 "$T/run_shared.log" | sed 's/^/# /'
sed -n 's/^\(not \)*ok - /&shared: /p; /^#/p' "$T/run_shared.log" | while read -r l; do echo "$l"; done
grep -q '^not ok' "$T/run_shared.log" && failed=$((failed + 1))
check "the program runs on the installed shared library" test $rc -eq 0
check "the dynamic loader took the installed library" \
    grep -q "$P/lib/$soname" <(LD_LIBRARY_PATH="$P/lib" ldd "$T/check_shared")

# C++ hosts (plugins of DCC tools) include the same header.
if command -v "${CXX:-c++}" >/dev/null; then
    printf '#include <cagebind.h>\n#include <cstring>\nint main() { cb_error e = {}; return e.code != CB_OK || std::strcmp(cb_version(), CB_VERSION) != 0; }\n' \
        >"$T/host.cc"
    # shellcheck disable=SC2046
    "${CXX:-c++}" -std=c++11 -Wall -Wextra -Werror $san -o "$T/host_cxx" "$T/host.cc" \
        $(pkg-config --cflags --libs cagebind) 2>"$T/cc.log" &&
        LD_LIBRARY_PATH="$P/lib" "$T/host_cxx"
    check "a C++ program builds and runs against the installed header and library" test $? -eq 0
fi

# Static: the archive with what pkg-config --static adds (-l: picks the
# archive over the shared library next to it).
# shellcheck disable=SC2046
"$CC" -std=c11 -Wall -Wextra -Werror $san -o "$T/check_static" "$here/install/lib_check.c" \
    $(pkg-config --cflags --static --libs cagebind | sed 's/-lcagebind\b/-l:libcagebind.a/') \
    -lm 2>"$T/cc.log"
check "a program links statically with pkg-config --static --libs cagebind" test $? -eq 0
check "the static program does not need libcagebind.so" \
    test -z "$(readelf -d "$T/check_static" | grep 'NEEDED.*libcagebind')"
(cd "$T" && ./check_static) >"$T/run_static.log" 2>&1
check "the statically linked program runs" test $? -eq 0

# The README's example, both ways: a model in a cube cage stretched to twice
# its height (mean value coordinates reproduce a linear map exactly).
sed -n '/^## As a library/,/^## /p' "$src/README.md" | sed -n '/^```c$/,/^```$/p' | sed '1d;$d' \
    >"$T/stretch.c"
check "the README has a C example under 'As a library'" grep -q 'int main' "$T/stretch.c"
cube_cage "$T/cage.obj"
printf 'v 0.5 0 0\nv -0.5 0 0\nv 0 0.5 0\nv 0 -0.3 0.2\nv 0.1 0 0.5\nv 0 0.2 -0.5\nf 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\n' >"$T/m.obj"
# shellcheck disable=SC2046
"$CC" -std=c11 -Wall -Wextra -Werror $san -o "$T/stretch" "$T/stretch.c" \
    $(pkg-config --cflags --libs cagebind) 2>"$T/cc.log" &&
    # shellcheck disable=SC2046
    "$CC" -std=c11 -Wall -Wextra -Werror $san -o "$T/stretch_static" "$T/stretch.c" \
        $(pkg-config --cflags --static --libs cagebind | sed 's/-lcagebind\b/-l:libcagebind.a/') \
        2>>"$T/cc.log"
check "the README's example builds, shared and static" test $? -eq 0
stretched() { # OUT.obj: every vertex of m.obj with z doubled
    awk 'NR == FNR { if ($1 == "v") { n++; x[n] = $2; y[n] = $3; z[n] = $4 } next }
         $1 == "v" { k++; d = ($2 - x[k])^2 + ($3 - y[k])^2 + ($4 - 2 * z[k])^2
                     if (d > 1e-24) bad = 1 }
         END { exit (bad || k != n || n == 0) }' "$T/m.obj" "$1"
}
LD_LIBRARY_PATH="$P/lib" "$T/stretch" "$T/cage.obj" "$T/m.obj" "$T/out.obj" 2>"$T/err"
check "the README's example (shared) writes the model stretched with its cage" stretched "$T/out.obj"
"$T/stretch_static" "$T/cage.obj" "$T/m.obj" "$T/out_static.obj" 2>"$T/err"
check "the README's example (static) writes the same" cmp -s "$T/out.obj" "$T/out_static.obj"
"$T/stretch_static" "$T/cage.obj" "$T/nothing.obj" "$T/out2.obj" 2>"$T/err"
check "the README's example names a missing file" grep -q "nothing.obj" "$T/err"

# The installed daemon finds its OpenAPI document without the source tree.
mkdir -p "$T/elsewhere"
(cd "$T/elsewhere" && exec env -u CB_SOURCE_DIR "$P/bin/cagebindd" --listen 127.0.0.1:0 \
    --data-dir "$T/data" --workers 1 >"$T/daemon.out" 2>"$T/daemon.log") &
daemon_pid=$!
URL=""
for _ in $(seq 1 100); do
    URL=$(sed -n 's/^listening on //p' "$T/daemon.out")
    [ -n "$URL" ] && break
    sleep 0.1
done
check "the installed cagebindd starts on a free loopback port" test -n "$URL"
code=$(curl -s -o "$T/openapi.yaml" -w '%{http_code}' "$URL/v1/openapi.yaml")
check "the installed cagebindd serves its installed OpenAPI document" \
    test "$code" = 200 -a -n "$(cmp "$T/openapi.yaml" "$src/docs/openapi.yaml" && echo same)"
kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
daemon_pid=""

# Staged (DESTDIR), then uninstalled: nothing of ours is left.
S=$T/stage
minst install DESTDIR="$S" PREFIX=/usr/local >"$T/install.log" 2>&1
check "make install DESTDIR=DIR PREFIX=/usr/local stages below DIR" \
    test -f "$S/usr/local/lib/$so" -a -f "$S/usr/local/bin/cagebindd"
check "the staged cagebind.pc names the final prefix" \
    grep -qx 'prefix=/usr/local' "$S/usr/local/lib/pkgconfig/cagebind.pc"
minst uninstall DESTDIR="$S" PREFIX=/usr/local >"$T/install.log" 2>&1
left=$(find "$S" ! -type d)
check "make uninstall removes every installed file" test $? -eq 0 -a -z "$left"
minst uninstall PREFIX="$P" >"$T/install.log" 2>&1
check "make uninstall PREFIX=DIR removes them there too" test -z "$(find "$P" ! -type d)"

[ "$failed" -eq 0 ]
