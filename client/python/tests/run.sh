#!/usr/bin/env bash
# The Python client's tests: the package installed with pip into a venv
# (Debian's Python with its numpy and setuptools, no network) and its pytest
# run against a real cagebindd from BUILD.
#   client/python/tests/run.sh [BUILD]     (default build/release)
# Prints pytest's report and "python: N passed, N failed". Without pytest or
# numpy: a failure under CI=true, else skipped with a message.
set -u
root=$(cd "$(dirname "$0")/../../.." && pwd)
BUILD=$(cd "${1:-$root/build/release}" && pwd) || exit 1
PY=${CB_PYTHON:-/usr/bin/python3}
if ! "$PY" -c 'import pytest, numpy, setuptools, venv' 2>/dev/null; then
    if [ "${CI:-}" = true ]; then
        echo "python: $PY lacks pytest, numpy, setuptools or venv; run scripts/deps.sh --test" >&2
        echo "python: 0 passed, 1 failed"
        exit 1
    fi
    echo "python: skipped ($PY lacks pytest, numpy, setuptools or venv; scripts/deps.sh --test)"
    exit 0
fi
[ -x "$BUILD/cagebindd" ] && [ -x "$BUILD/cagebind" ] || {
    echo "python: $BUILD/cagebindd or cagebind is missing; run make" >&2
    exit 1
}
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
# The install a Debian user does: pip from a venv that sees the system's numpy.
"$PY" -m venv --system-site-packages "$T/venv" || exit 1
cp -r "$root/client/python" "$T/src" && rm -rf "$T/src/build" "$T/src"/*.egg-info
if ! "$T/venv/bin/pip" install -q --no-index --no-build-isolation "$T/src" >"$T/pip.log" 2>&1; then
    cat "$T/pip.log" >&2
    echo "python: pip install client/python failed"
    echo "python: 0 passed, 1 failed"
    exit 1
fi
cd "$T" || exit 1
CAGEBIND_BUILD=$BUILD CAGEBIND_TEST_INSTALLED=1 "$T/venv/bin/python" -m pytest -p no:cacheprovider \
    -q -rfE --junitxml="$T/junit.xml" "$root/client/python/tests" 2>&1
rc=$?
"$PY" - "$T/junit.xml" <<'PYEOF'
import sys, xml.etree.ElementTree as ET
try:
    r = ET.parse(sys.argv[1]).getroot()
    s = r if r.tag == "testsuite" else r.find("testsuite")
    t, f, e, k = (int(s.get(a, 0)) for a in ("tests", "failures", "errors", "skipped"))
    print("python: %d passed, %d failed" % (t - f - e - k, f + e))
except (OSError, ET.ParseError):
    print("python: 0 passed, 1 failed")
PYEOF
exit $rc
