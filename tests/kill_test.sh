#!/usr/bin/env bash
# The kill test (the CI tier "kill"): cagebindd SIGKILLed at 20 random
# moments under a load of uploads, binds and deletes; see
# tests/kill/kill_test.py. Bounded to 150 s; ends with "kill: N passed, N failed".
#   tests/kill_test.sh BUILD_DIR [--kills N] [--seed S]
set -u
BUILD=${1:?usage: tests/kill_test.sh BUILD_DIR [--kills N] [--seed S]}
shift
if [ ! -x "$BUILD/cagebindd" ]; then
    echo "kill: $BUILD/cagebindd is not built"
    echo "kill: 0 passed, 1 failed"
    exit 1
fi
if [ ! -x /usr/bin/python3 ]; then
    echo "kill: /usr/bin/python3 is missing (Debian's python3)"
    echo "kill: 0 passed, 1 failed"
    exit 1
fi
timeout -k 5 150 /usr/bin/python3 "$(dirname "$0")/kill/kill_test.py" "$BUILD" "$@"
rc=$?
if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
    echo "kill: the test ran past 150 s"
    echo "kill: 0 passed, 1 failed"
fi
exit "$rc"
