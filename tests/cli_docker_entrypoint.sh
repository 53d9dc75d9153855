#!/usr/bin/env bash
# The image's entry point and HEALTHCHECK scripts (docker/entrypoint.sh,
# docker/healthcheck.sh) on this machine: which flags they pass, what they
# refuse, and a real cagebindd started through them on loopback. The image
# itself is built and tried by scripts/docker-test.sh (make docker-test).
#   tests/cli_docker_entrypoint.sh BUILD_DIR
set -u
BUILD=${1:?usage: tests/cli_docker_entrypoint.sh BUILD_DIR}
here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"
entry=$here/../docker/entrypoint.sh
health=$here/../docker/healthcheck.sh
check_diag() { head -n 5 "$T/err" 2>/dev/null; }

# Fake daemons: each records its arguments in $T/args. "new" lists the
# authentication and TLS flags in its --help, "old" does not.
fake() { # name, extra help lines
    cat >"$T/$1" <<EOF
#!/bin/sh
if [ "\$1" = --help ]; then
    printf '%s\n' 'usage: cagebindd [options]' '  --listen HOST:PORT        address' $2
    exit 0
fi
printf '%s\n' "\$@" >"$T/args"
EOF
    chmod +x "$T/$1"
}
fake new "'  --tokens FILE             tokens' '  --insecure-no-auth        none' '  --tls-cert FILE  c' '  --tls-key FILE   k'"
fake old ""
run() { # daemon, command line...: status in $rc, stderr in $T/err
    local d=$1; shift
    rm -f "$T/args"
    env CAGEBIND_DAEMON="$T/$d" CAGEBIND_STATE_DIR="$T/state" CAGEBIND_TOKENS="$T/tokens" \
        CAGEBIND_TLS_CERT="$T/cert" CAGEBIND_TLS_KEY="$T/key" "$@" >"$T/out" 2>"$T/err"
    rc=$?
}
args_has() { [ -e "$T/args" ] && tr '\n' ' ' <"$T/args" | grep -qF -- "$1"; }
started_with() { [ "$rc" = 0 ] && args_has "$1"; }
started_without() { [ "$rc" = 0 ] && [ -e "$T/args" ] && ! args_has "$1"; }

run new env CAGEBIND_LISTEN=0.0.0.0:8080 "$entry"
check "without a token file, 0.0.0.0 is refused (status 2, naming the remedy)" \
    sh -c "[ $rc = 2 ] && [ ! -e '$T/args' ] && grep -q 'CAGEBIND_INSECURE_NO_AUTH=1' '$T/err'"
run new env CAGEBIND_LISTEN=127.0.0.1:8080 "$entry" --listen 0.0.0.0:9000
check "a --listen flag counts for that check too" sh -c "[ $rc = 2 ] && grep -q '0.0.0.0:9000' '$T/err'"
run new env CAGEBIND_LISTEN=127.0.0.1:8080 "$entry" --workers 2
check "loopback without tokens starts with --listen, --data-dir and the flags" \
    sh -c "[ $rc = 0 ] && [ \"\$(tr '\n' ' ' <'$T/args')\" = '--listen 127.0.0.1:8080 --data-dir $T/state/data --workers 2 ' ]"
check "and makes the data and cache folders" sh -c "[ -d '$T/state/data' ] && [ -d '$T/state/cache' ]"

run new env CAGEBIND_LISTEN=0.0.0.0:8080 CAGEBIND_INSECURE_NO_AUTH=1 "$entry"
check "CAGEBIND_INSECURE_NO_AUTH=1 passes --insecure-no-auth" started_with --insecure-no-auth
check "and warns that it serves without authentication" grep -q 'without authentication' "$T/err"
run old env CAGEBIND_LISTEN=0.0.0.0:8080 CAGEBIND_INSECURE_NO_AUTH=1 "$entry"
check "a daemon without --insecure-no-auth is not given it" started_without --insecure-no-auth

echo 'x' >"$T/tokens"
run new env CAGEBIND_LISTEN=0.0.0.0:8080 "$entry"
check "a token file is passed as --tokens FILE" started_with "--tokens $T/tokens"
run old env CAGEBIND_LISTEN=127.0.0.1:8080 "$entry"
check "a token file the daemon cannot use stops the start" \
    sh -c "[ $rc = 2 ] && [ ! -e '$T/args' ] && grep -q 'not starting without authentication' '$T/err'"
rm -f "$T/tokens"

echo c >"$T/cert"
run new env CAGEBIND_LISTEN=127.0.0.1:8080 "$entry"
check "a certificate without its key is refused" sh -c "[ $rc = 2 ] && grep -q 'TLS needs both' '$T/err'"
echo k >"$T/key"
run new env CAGEBIND_LISTEN=127.0.0.1:8080 "$entry"
check "certificate and key are passed as --tls-cert and --tls-key" \
    started_with "--tls-cert $T/cert --tls-key $T/key"
rm -f "$T/cert" "$T/key"

run new "$entry" token add --tokens /tmp/t alice --role admin
check "token add|revoke goes to cagebindd as given" \
    started_with "token add --tokens /tmp/t alice --role admin"
run new "$entry" sh -c 'echo other'
check "any other command runs as given" grep -qx other "$T/out"

# The real daemon through the entry point, and the HEALTHCHECK against it.
CAGEBIND_DAEMON="$BUILD/cagebindd" CAGEBIND_STATE_DIR="$T/real" CAGEBIND_TOKENS="$T/none" \
    CAGEBIND_LISTEN=127.0.0.1:0 "$entry" >"$T/daemon.out" 2>"$T/daemon.log" &
daemon_pid=$!
URL=""
for _ in $(seq 1 300); do
    URL=$(sed -n 's/^listening on //p' "$T/daemon.out")
    [ -n "$URL" ] && break
    sleep 0.1
done
check "cagebindd starts through the entry point on loopback" [ -n "$URL" ]
port=${URL##*:}
# Ready once the job workers have warmed up their engine: seconds on a
# loaded machine.
ready=1
for _ in $(seq 1 600); do
    CAGEBIND_LISTEN="127.0.0.1:$port" CAGEBIND_TLS_CERT="$T/none" sh "$health" 2>/dev/null && {
        ready=0
        break
    }
    sleep 0.1
done
check "the HEALTHCHECK passes once /readyz answers 200" [ "$ready" = 0 ]
check "its store is in CAGEBIND_STATE_DIR/data" sh -c "[ -n \"\$(ls -A '$T/real/data')\" ]"
kill "$daemon_pid" && wait "$daemon_pid" 2>/dev/null
daemon_pid=""
CAGEBIND_LISTEN="127.0.0.1:$port" CAGEBIND_TLS_CERT="$T/none" sh "$health" 2>/dev/null
check "and fails once the daemon is gone" [ $? != 0 ]

echo "1..$n"
[ "$failed" -eq 0 ]
