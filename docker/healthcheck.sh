#!/bin/sh
# The image's HEALTHCHECK: GET /readyz on the daemon's own port, over TLS
# when the entry point enabled it (docker/entrypoint.sh). It asks its own
# process on loopback and sends no credential, so the certificate's name is
# not checked (-k): a certificate for the public name would not match.
set -eu
listen=${CAGEBIND_LISTEN:-0.0.0.0:8080}
cert=${CAGEBIND_TLS_CERT:-/run/secrets/cagebind-tls-cert}
host=${listen%:*}
case "$host" in
0.0.0.0 | "") host=127.0.0.1 ;;
"[::]") host="[::1]" ;;
esac
if [ -f "$cert" ]; then
    exec curl -fsS -k -o /dev/null --max-time 4 "https://$host:${listen##*:}/readyz"
fi
exec curl -fsS -o /dev/null --max-time 4 "http://$host:${listen##*:}/readyz"
