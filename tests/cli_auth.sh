#!/usr/bin/env bash
# Tokens end to end: `cagebindd token` makes and revokes them, a daemon
# started with --tokens answers 401 without one, the client sends one with
# --token or CAGEBIND_TOKEN, SIGHUP reads the file again, and without tokens
# the daemon refuses a non-loopback address. Prints TAP-style lines.
set -u
BUILD=${1:?usage: cli_auth.sh BUILD_DIR}
here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
D="$BUILD/cagebindd"

tok=$("$D" token add --tokens "$T/tokens" alice --quota-jobs 4 2>"$T/err")
check "token add prints a new token" test "${#tok}" -eq 46 -a "${tok:0:3}" = cb_
check "the token file has mode 0600" test "$(stat -c %a "$T/tokens")" = 600
check "the token file keeps no token" bash -c "! grep -q -- '${tok:3}' '$T/tokens'"
check "token list prints tenant, role and quotas" \
    test "$("$D" token list --tokens "$T/tokens")" = "alice user 0 4"
"$D" token add --tokens "$T/tokens" alice >/dev/null 2>"$T/err"
check "a second token for a name is refused" test $? -eq 1 -a -n "$(grep 'already has a token' "$T/err")"
"$D" token add --tokens "$T/tokens" 'bad name' >/dev/null 2>"$T/err"
check "a bad tenant name is a usage error" test $? -eq 2
admin=$("$D" token add --tokens "$T/tokens" ops --role admin 2>/dev/null)

if ! start_daemon --workers 1 --tokens "$T/tokens"; then
    fail "cagebindd --tokens starts"
    tail -n 20 "$T/daemon.log" | sed 's/^/# /'
    exit 1
fi
ok "cagebindd --tokens starts"

code=$(curl -s -o "$T/body" -D "$T/hdrs" -w '%{http_code}' "$URL/v1/meshes")
check "no token: 401" test "$code" = 401
check "no token: WWW-Authenticate: Bearer" grep -qi '^WWW-Authenticate: Bearer' "$T/hdrs"
check "no token: a problem document" grep -q 'urn:cagebind:problem:unauthorized' "$T/body"
code=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $tok" "$URL/v1/meshes")
check "alice's token: 200" test "$code" = 200
code=$(curl -s -o /dev/null -w '%{http_code}' "$URL/livez")
check "/livez needs no token" test "$code" = 200

cube_cage "$T/cage.obj"
printf 'v 0.5 0 0\nv -0.5 0 0\nv 0 0.5 0\nv 0 -0.3 0.2\nf 1 2 3\nf 1 3 4\n' >"$T/m.obj"
"$CB" --server "$URL" bind "$T/m.obj" "$T/cage.obj" --method mvc -o "$T/a.npy" -q 2>"$T/err"
rc=$?
check "the client without a token exits 2" test $rc -eq 2
check "the client without a token says 401" grep -q '401' "$T/err"
"$CB" --server "$URL" --token "$tok" bind "$T/m.obj" "$T/cage.obj" --method mvc -o "$T/a.npy" -q 2>"$T/err"
check "the client with --token binds" test $? -eq 0 -a -s "$T/a.npy"
CAGEBIND_TOKEN="$tok" "$CB" --server "$URL" jobs >"$T/jobs" 2>"$T/err"
check "the client with CAGEBIND_TOKEN lists its jobs" test $? -eq 0
check "the log names the tenant" grep -q 'tenant=alice' "$T/daemon.log"
check "the log never holds a token" bash -c "! grep -q -- '${tok:3}' '$T/daemon.log'"

# SIGHUP: a revoked token stops working, a new one starts.
"$D" token revoke --tokens "$T/tokens" alice 2>/dev/null
bob=$("$D" token add --tokens "$T/tokens" bob 2>/dev/null)
kill -HUP "$daemon_pid"
code=""
for _ in $(seq 1 50); do
    code=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $tok" "$URL/v1/meshes")
    [ "$code" = 401 ] && break
    sleep 0.1
done
check "after SIGHUP the revoked token gets 401" test "$code" = 401
code=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $bob" "$URL/v1/meshes")
check "after SIGHUP the new token gets 200" test "$code" = 200
code=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $bob" "$URL/metrics")
check "a user token gets 403 on /metrics" test "$code" = 403
code=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $admin" "$URL/metrics")
check "an admin token gets /metrics" test "$code" = 200
check "the daemon is still running after SIGHUP" kill -0 "$daemon_pid"
kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
daemon_pid=""

# Without tokens: loopback only, unless --insecure-no-auth.
timeout 20 "$D" --listen 0.0.0.0:0 --data-dir "$T/data2" >/dev/null 2>"$T/err"
rc=$?
check "without --tokens, 0.0.0.0 is refused" test $rc -eq 1
check "the refusal explains --tokens and --insecure-no-auth" \
    grep -q 'without authentication.*--tokens.*--insecure-no-auth' "$T/err"
if start_daemon --workers 1 --insecure-no-auth; then
    body=""
    for _ in $(seq 1 100); do
        body=$(curl -s "$URL/readyz")
        grep -q '"ready":true' <<<"$body" && break
        sleep 0.1
    done
    check "--insecure-no-auth: /readyz says so" grep -q '"auth":"insecure"' <<<"$body"
    check "--insecure-no-auth: a warning at start" grep -q 'level=warn.*insecure-no-auth' "$T/daemon.log"
else
    fail "cagebindd --insecure-no-auth starts"
fi
[ "$failed" -eq 0 ]
