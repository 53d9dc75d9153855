#!/bin/sh
# The image's entry point (docker/Dockerfile; docs/deploy.md).
#   entrypoint [cagebindd flags...]   serve: --listen, --data-dir and, when
#                                     their files are mounted, --tokens and
#                                     --tls-cert/--tls-key, then the flags
#   entrypoint token add|revoke ...   cagebindd's token commands
#   entrypoint COMMAND ...            any other command (cagebind, sh)
# Environment: CAGEBIND_LISTEN (default 0.0.0.0:8080), CAGEBIND_TOKENS
# (default /run/secrets/cagebind-tokens), CAGEBIND_TLS_CERT and
# CAGEBIND_TLS_KEY (default /run/secrets/cagebind-tls-cert, -key),
# CAGEBIND_INSECURE_NO_AUTH=1 (serve another address than loopback without
# tokens), CAGEBIND_STATE_DIR (default /var/lib/cagebind).
#
# Each optional flag is passed only when its file exists and the daemon's
# --help lists it; a token file the daemon cannot use stops the start, so
# the image never serves without authentication by accident. Without tokens,
# an address other than loopback is refused here too, as cagebindd refuses
# it, unless CAGEBIND_INSECURE_NO_AUTH=1.
set -eu

daemon=${CAGEBIND_DAEMON:-/usr/local/bin/cagebindd}
state=${CAGEBIND_STATE_DIR:-/var/lib/cagebind}
tokens=${CAGEBIND_TOKENS:-/run/secrets/cagebind-tokens}
cert=${CAGEBIND_TLS_CERT:-/run/secrets/cagebind-tls-cert}
key=${CAGEBIND_TLS_KEY:-/run/secrets/cagebind-tls-key}
listen=${CAGEBIND_LISTEN:-0.0.0.0:8080}

die() {
    echo "entrypoint: $*" >&2
    exit 2
}

case "${1:-}" in
"" | -*) ;;
token) exec "$daemon" "$@" ;;
*) exec "$@" ;;
esac

# A --listen among the flags wins over CAGEBIND_LISTEN, as it would in the
# daemon (the last one counts).
prev=""
for a in "$@"; do
    case "$a" in --listen=*) listen=${a#--listen=} ;; esac
    [ "$prev" = --listen ] && listen=$a
    prev=$a
done

help=$("$daemon" --help) || die "$daemon --help failed"
has_flag() { printf '%s\n' "$help" | grep -qE -- "^ +$1( |\$)"; }

host=${listen%:*}
case "$host" in
127.* | localhost | "[::1]") loopback=1 ;;
*) loopback=0 ;;
esac

set -- --listen "$listen" --data-dir "$state/data" "$@"
if [ -f "$tokens" ]; then
    has_flag --tokens ||
        die "$tokens is mounted but this cagebindd has no --tokens: not starting without authentication"
    set -- "$@" --tokens "$tokens"
elif [ "$loopback" = 0 ]; then
    [ "${CAGEBIND_INSECURE_NO_AUTH:-}" = 1 ] ||
        die "no token file at $tokens, and $listen is not a loopback address: mount one as a secret or volume (docs/deploy.md), or set CAGEBIND_INSECURE_NO_AUTH=1 to serve without authentication"
    echo "entrypoint: warning: serving $listen without authentication (CAGEBIND_INSECURE_NO_AUTH=1)" >&2
    if has_flag --insecure-no-auth; then set -- "$@" --insecure-no-auth; fi
fi
if [ -f "$cert" ] || [ -f "$key" ]; then
    if [ ! -f "$cert" ] || [ ! -f "$key" ]; then die "TLS needs both $cert and $key"; fi
    has_flag --tls-cert || die "$cert is mounted but this cagebindd has no --tls-cert"
    set -- "$@" --tls-cert "$cert" --tls-key "$key"
fi
# Compiled OpenCL programs next to the data (the image sets the same).
export CAGEBIND_CACHE_DIR="${CAGEBIND_CACHE_DIR:-$state/cache}"
mkdir -p "$state/data" "$CAGEBIND_CACHE_DIR"
exec "$daemon" "$@"
