#!/usr/bin/env bash
# The Blender add-on test (tests/blender/test_addon.py) in a headless Blender,
# with a temporary user scripts directory to install the add-on into.
#   tests/blender/run.sh [BUILD]     (default build/release)
# Without blender: a failure under CI=true, else skipped with a message.
set -u
root=$(cd "$(dirname "$0")/../.." && pwd)
BUILD=$(cd "${1:-$root/build/release}" && pwd) || exit 1
BLENDER=${BLENDER:-blender}
if ! command -v "$BLENDER" >/dev/null; then
    if [ "${CI:-}" = true ]; then
        echo "blender: $BLENDER is missing; install it with scripts/deps.sh --test" >&2
        echo "blender: 0 passed, 1 failed"
        exit 1
    fi
    echo "blender: skipped ($BLENDER is not installed; scripts/deps.sh --test)"
    exit 0
fi
make -s -C "$root" blender-addon || exit 1
scripts=$(mktemp -d)
trap 'rm -rf "$scripts"' EXIT
BLENDER_USER_SCRIPTS=$scripts CAGEBIND_BUILD=$BUILD CAGEBIND_ADDON_ZIP=$root/build/cagebind-blender.zip \
    timeout 300 "$BLENDER" -b --factory-startup --python-exit-code 1 \
    --python "$root/tests/blender/test_addon.py" 2>&1 |
    grep -vE '^(Blender [0-9.]+|Read prefs:|addon_utils.disable: .* not disabled|(Info: )?Modules Installed .*|)$'
exit "${PIPESTATUS[0]}"
