#!/usr/bin/env bash
# cagebindd over HTTPS with a self-signed certificate made here: curl with
# --cacert and the cagebind client with --cacert or CAGEBIND_CACERT are
# answered; without the certificate, or in plain HTTP, nothing is. Prints
# TAP-style lines.
set -u
BUILD=${1:?usage: cli_tls.sh BUILD_DIR}
here=$(cd "$(dirname "$0")" && pwd)
. "$here/lib.sh"

if ! command -v openssl >/dev/null; then
    if [ "${CI:-}" = true ]; then
        fail "openssl makes a certificate (missing: scripts/deps.sh --test)"
        exit 1
    fi
    echo "# skip: no openssl to make a certificate (scripts/deps.sh --test)"
    exit 0
fi
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
    -keyout "$T/key.pem" -out "$T/cert.pem" -days 2 -subj /CN=localhost \
    -addext subjectAltName=IP:127.0.0.1 >/dev/null 2>&1
check "openssl makes a self-signed certificate for 127.0.0.1" test -s "$T/cert.pem"

if ! start_daemon --workers 1 --engine cpu --tls-cert "$T/cert.pem" --tls-key "$T/key.pem"; then
    fail "cagebindd starts with --tls-cert and --tls-key"
    tail -n 20 "$T/daemon.log" | sed 's/^/# /'
    exit 1
fi
check "cagebindd prints an https:// address" test "${URL#https://127.0.0.1:}" != "$URL"
check "the start log names the scheme" grep -q 'scheme=https' "$T/daemon.log"

code=$(curl -s -o /dev/null -w '%{http_code}' --cacert "$T/cert.pem" "$URL/livez")
check "curl --cacert gets /livez (200)" test "$code" = 200
curl -s -o /dev/null "$URL/livez" 2>/dev/null
check "curl without the certificate refuses the server (exit 60)" test $? -eq 60
plain=http://${URL#https://}
curl -s -o /dev/null --max-time 10 "$plain/livez"
rc=$?
check "plain HTTP to the TLS port gets no answer (curl exit $rc)" test $rc -ne 0
code=$(curl -s -o /dev/null -w '%{http_code}' --cacert "$T/cert.pem" "$URL/livez")
check "the daemon serves TLS after a plain HTTP client" test "$code" = 200

cube_cage "$T/cage.obj"
printf 'v 0.5 0 0\nv -0.5 0 0\nv 0 0.5 0\nv 0 -0.3 0.2\nv 0.1 0 0.5\nv 0 0.2 -0.5\nf 1 3 5\nf 3 2 5\nf 2 4 5\nf 4 1 5\n' >"$T/m.obj"
"$CB" --server "$URL" --cacert "$T/cert.pem" bind "$T/m.obj" "$T/cage.obj" --method mvc \
    -o "$T/w.npy" -q 2>"$T/err"
check "cagebind --cacert binds over HTTPS" test $? -eq 0 -a -s "$T/w.npy"
CAGEBIND_CACERT="$T/cert.pem" "$CB" --server "$URL" jobs >"$T/jobs" 2>"$T/err"
check "cagebind with CAGEBIND_CACERT lists the jobs" test $? -eq 0
"$CB" --server "$URL" jobs >"$T/jobs" 2>"$T/err"
rc=$?
check "cagebind without the certificate fails (exit $rc)" test $rc -ne 0
check "and says why" grep -qi 'certificate' "$T/err"
"$CB" --server "$URL" --cacert "$T/none.pem" jobs 2>"$T/err"
rc=$?
check "--cacert of a missing file is a usage error (exit $rc)" test $rc -eq 2
check "naming the file" grep -q "none.pem" "$T/err"

"$BUILD/cagebindd" --listen 127.0.0.1:0 --data-dir "$T/d2" --tls-cert "$T/cert.pem" \
    >/dev/null 2>"$T/err2"
check "--tls-cert without --tls-key is refused (exit 1)" test $? -eq 1
check "naming the missing flag" grep -q -- '--tls-cert needs --tls-key' "$T/err2"

echo "1..$n"
[ "$failed" -eq 0 ]
