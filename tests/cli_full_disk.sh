#!/usr/bin/env bash
# The daemon on a full disk: its data directory on a 24 MiB tmpfs, filled
# with uploads until they are refused with 507; a bind is then 507 too,
# never 500; DELETE still works (the reserve, --reserve, is released for it)
# and frees space, and uploads and binds work again without a restart.
# Needs root for mount: skipped outside CI when mounting is not permitted,
# a failure in CI. Prints TAP lines.
#   tests/cli_full_disk.sh BUILD_DIR
set -u
BUILD=${1:?usage: tests/cli_full_disk.sh BUILD_DIR}
. "$(dirname "$0")/lib.sh"

DISK=$T/disk
mkdir -p "$DISK"
if ! mount -t tmpfs -o size=24m tmpfs "$DISK" 2>"$T/mount.err"; then
    if [ "${CI:-}" = true ]; then
        fail "a 24 MiB tmpfs can be mounted for the full-disk test" "$(cat "$T/mount.err")"
        exit 1
    fi
    echo "# skip: cannot mount a tmpfs here ($(head -c 200 "$T/mount.err"))"
    exit 0
fi
full_disk_cleanup() {
    if [ -n "$daemon_pid" ]; then kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null; fi
    daemon_pid=""
    umount "$DISK" 2>/dev/null || umount -l "$DISK"
    lib_cleanup
}
trap full_disk_cleanup EXIT

check_diag() { head -c 300 "$T/body" 2>/dev/null; }
req() { # method path [curl args...]; sets $code, body in $T/body
    local m=$1 p=$2; shift 2
    code=$(curl -s -o "$T/body" -w '%{http_code}' -X "$m" "$URL$p" "$@")
}
field() { sed -n "s/.*\"$1\":\"\\([^\"]*\\)\".*/\\1/p" "$2" | head -n 1; }
# points_obj FILE N SEED: N random points and one triangle (a valid mesh
# whose bytes are the seed's own).
points_obj() {
    awk -v n="$2" -v seed="$3" 'BEGIN {
        srand(seed)
        for (i = 0; i < n; i++) printf "v %.7f %.7f %.7f\n", rand() - 0.5, rand() - 0.5, rand() - 0.5
        print "f 1 2 3" }' >"$1"
}
upload() { # route file -> $code, id in $id
    req POST "$1" --data-binary "@$2" -H 'Content-Type: model/obj'
    id=$(field id "$T/body")
}
bind() { # mesh cage -> $code, job in $job
    req POST /v1/bindings -H 'Content-Type: application/json' \
        --data "{\"mesh\":\"$1\",\"cage\":\"$2\",\"method\":\"mvc\"}"
    job=$(field id "$T/body")
}
wait_job() { # job -> $state
    state=""
    for _ in $(seq 1 300); do
        req GET "/v1/jobs/$1"
        state=$(field state "$T/body")
        case $state in queued | running | "") sleep 0.1 ;; *) return ;; esac
    done
}

start_daemon --data-dir "$DISK/data" --engine cpu --workers 1 || {
    fail "the daemon starts on the tmpfs" "$(tail -n 5 "$T/daemon.log")"
    exit 1
}
check "the reserve is made in the data directory" [ -f "$DISK/data/reserve" ]

cube_cage "$T/cage.obj"
upload /v1/cages "$T/cage.obj"
cage=$id
check "a cage uploads (201)" [ "$code" = 201 ]
points_obj "$T/small.obj" 2000 1
upload /v1/meshes "$T/small.obj"
small=$id
check "a mesh to bind later uploads (201)" [ "$code" = 201 ]

# Fill: 1 MiB meshes, then smaller ones, until each size is refused.
big=() codes=""
for size in 36000 4000 300; do
    for i in $(seq 1 40); do
        points_obj "$T/fill.obj" "$size" "$size$i"
        upload /v1/meshes "$T/fill.obj"
        codes="$codes $code"
        [ "$code" = 201 ] && big+=("$id")
        [ "$code" = 201 ] || break
    done
done
check "uploads fill the disk until they are refused with 507" \
    [ "${#big[@]}" -gt 5 ] && [ "$code" = 507 ]
echo "# uploads stored before the disk was full: ${#big[@]}; statuses:$codes"
check "no upload was answered 500" [ "${codes/500/}" = "$codes" ]
req GET /livez
check "livez answers on the full disk" [ "$code" = 200 ]

bind "$small" "$cage"
if [ "$code" = 202 ]; then wait_job "$job"; fi
check "a bind on the full disk is 507 (at submission or as the job's problem)" \
    [ "$code" = 507 ] || { [ "$code" = 202 ] && [ "$state" = failed ] && grep -q '"status":507' "$T/body"; }

req DELETE "/v1/meshes/${big[0]}"
check "DELETE of a mesh works on the full disk (204)" [ "$code" = 204 ]
req DELETE "/v1/meshes/${big[1]}"
check "a second DELETE works too (204)" [ "$code" = 204 ]
req GET "/v1/meshes/${big[0]}"
check "the deleted mesh is gone (404)" [ "$code" = 404 ]

points_obj "$T/again.obj" 20000 99
upload /v1/meshes "$T/again.obj"
check "after the deletes an upload works again without a restart (201)" [ "$code" = 201 ]
bind "$small" "$cage"
check "a bind is accepted again (202)" [ "$code" = 202 ]
wait_job "$job"
check "and its job succeeds" [ "$state" = succeeded ]

# Deleting everything brings the reserve back.
for m in "${big[@]:2}" "$id"; do req DELETE "/v1/meshes/$m"; done
for _ in $(seq 1 50); do
    [ -f "$DISK/data/reserve" ] && break
    sleep 0.1
done
check "the reserve is made again once the space is back" [ -f "$DISK/data/reserve" ]
check "the log has no 500 answer" [ "$(grep -c 'status=500' "$T/daemon.log")" = 0 ]
kill "$daemon_pid" && wait "$daemon_pid"
daemon_pid=""
echo "# full disk: ${#big[@]} uploads before 507, then 2 deletes, 1 upload and 1 bind"
[ "$failed" -eq 0 ]
