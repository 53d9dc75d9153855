#!/usr/bin/env bash
# Schemathesis (pinned, from scripts/deps.sh --test) against a real cagebindd:
# a daemon on a free loopback port with a temporary data directory and the
# CPU engine, fuzzed from its own /v1/openapi.yaml with every check; any
# failure or server error fails the run. Operations tagged "planned" in
# docs/openapi.yaml are left out while the daemon does not route them
# (schemathesis/hooks.py).
#   tests/schemathesis.sh [BUILD]        (default build/release)
# Environment: CB_ST_EXAMPLES (examples per operation, default 30),
# CB_ST_SEED (default 1; "random" for a new one), CB_VENV (default build/venv).
set -u
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/.." && pwd)
BUILD=${1:-$root/build/release} # lib.sh runs $BUILD/cagebindd
. "$here/lib.sh"
st=${CB_VENV:-$root/build/venv}/bin/schemathesis
if [ ! -x "$st" ]; then
    echo "schemathesis: $st is missing; run scripts/deps.sh --test" >&2
    exit 1
fi
if ! start_daemon --engine cpu --workers 1 --request-workers 2 --max-queue 8 \
    --openapi "$root/docs/openapi.yaml"; then
    echo "schemathesis: cagebindd printed no address" >&2
    cat "$T/daemon.log" >&2
    exit 1
fi
# hooks.py makes a mesh, a cage and a binding on the daemon before the run.
# --request-retries: a request that fails at the transport level is sent
# again (twice at most). About one run in five had lost one connection
# ("Connection aborted" on a HEAD of the weights; never reproduced with curl
# or http.client); the checks judge answers, and a daemon that dies or
# answers 5xx still fails the run below.
export CB_ST_URL=$URL
seed=()
[ "${CB_ST_SEED:-1}" = random ] || seed=(--seed "${CB_ST_SEED:-1}")
mkdir -p "$T/report"
cd "$T" || exit 1
# One worker: with two, hypothesis now and then fails inside CPython's ast
# module ("AST constructor recursion depth mismatch", its lambda
# descriptions parsed from two threads at once), an error of the tool, not
# an answer of the daemon.
SCHEMATHESIS_HOOKS="$here/schemathesis/hooks.py" \
    "$st" --no-color --config-file "$here/schemathesis/schemathesis.toml" \
    run "$URL/v1/openapi.yaml" \
    --checks all --max-examples "${CB_ST_EXAMPLES:-30}" "${seed[@]}" \
    --workers 1 --request-timeout 60 --request-retries 2 \
    --report junit --report-dir "$T/report" >"$T/run.log" 2>&1
rc=$?
# Schemathesis's own report, less its pytest-style closing rule ("=== 1
# warning in 17s ==="): that line counts no test case, and CI's reading of
# the output would take it for a run that tested nothing.  The closing line
# below counts them.
grep -vE '^=+ .* in [0-9.]+m?s =+$' "$T/run.log"
if ! kill -0 "$daemon_pid" 2>/dev/null; then
    echo "schemathesis: cagebindd died during the run" >&2
    tail -n 40 "$T/daemon.log" >&2
    rc=1
fi
# Stopped here rather than at exit, so that a sanitizer build's report at
# shutdown (tests/schemathesis.sh build/sanitize) is read below.
kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
daemon_pid=""
if grep -qE 'ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:' "$T/daemon.log"; then
    echo "schemathesis: the sanitizers reported:" >&2
    grep -E -A 12 'ERROR: (AddressSanitizer|LeakSanitizer)|runtime error:' "$T/daemon.log" | head -n 60 >&2
    rc=1
fi
# The daemon's own log: any request it answered with a 5xx is a failure too.
if grep -q 'status=5[0-9][0-9]' "$T/daemon.log"; then
    echo "schemathesis: the daemon answered 5xx:" >&2
    grep 'status=5[0-9][0-9]' "$T/daemon.log" | head -n 20 >&2
    rc=1
fi
# What reached the daemon: requests by route and status.
echo "schemathesis: requests the daemon answered, by route and status:"
sed -n 's/.* method="\{0,1\}\([A-Z]*\)"\{0,1\} path="\{0,1\}\([^ "]*\)"\{0,1\} status=\([0-9]*\).*/\1 \2 \3/p' "$T/daemon.log" |
    sed -e 's/sha256:[0-9a-f]\{64\}/{id}/g' -e 's/job-[0-9a-f]\{24\}/{id}/g' -e 's/?.*\( [0-9]*\)$/\1/' |
    awk 'NR == FNR {split("GET HEAD POST DELETE", ms); for (i in ms) ok[ms[i] " " $0] = 1; next}
         ok[$1 " " $2]' <(sed -n 's/^  \(\/.*\):$/\1/p' "$root/docs/openapi.yaml") - |
    sort | uniq -c |
    awk '{k = $2 " " $3; s[k] = s[k] " " $4 ":" $1} END {for (k in s) printf "  %-40s%s\n", k, s[k]}' | sort
# One closing line: the test cases schemathesis generated and how many failed.
cases=$(sed -n 's/^ *\([0-9][0-9]*\) generated.*/\1/p' "$T/run.log" | tail -n 1)
failures=$(sed -n 's/.* found \([0-9][0-9]*\) unique failure.*/\1/p' "$T/run.log" | tail -n 1)
[ "$rc" -eq 0 ] || [ "${failures:-0}" -gt 0 ] || failures=1
echo "schemathesis: $(( ${cases:-0} - ${failures:-0} )) passed, ${failures:-0} failed"
exit "$rc"
