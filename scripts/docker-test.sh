#!/usr/bin/env bash
# The image of docker/Dockerfile, built and tried without a Docker engine
# (make docker-test; the docker tier of .ci/run). Needs root and the tools of
# scripts/deps.sh --test (podman, debootstrap, hadolint in build/venv).
#   1. hadolint and shellcheck on docker/: zero warnings; compose.yaml's
#      volume and secret; the systemd unit's verify and hardening score;
#   2. a Debian 12 base: debootstrap --variant=minbase bookworm, cached as
#      build/docker/bookworm-minbase.tar, imported as localhost/cagebind-base;
#   3. podman build --isolation chroot with BASE=localhost/cagebind-base
#      (podman's layer cache makes a second build quick);
#   4. the image's configuration (user, volume, port, HEALTHCHECK) and its
#      runtime stage (every library found, no compiler, no -dev package);
#   5. podman image mount, then the image's entry point under chroot with
#      /proc, /sys and /dev bound, as the image's user (setpriv), on a
#      loopback port of 0, a host folder as the volume: HEALTHCHECK,
#      /readyz's engine, tests/smoke.sh, a graceful SIGTERM.
# Containers themselves are not started: a sandbox may refuse them (crun
# setting rlimits), and chroot runs the image's own files all the same.
# Prints TAP lines and "docker: N passed, N failed" at the end. Outside CI a
# missing tool skips with a message; under CI=true it fails.
# Environment: CB_DEBIAN_MIRROR (debootstrap's mirror; its default if unset),
# CB_DOCKER_FRESH=1 (bootstrap and import the base again), CB_DOCKER_KEEP=1
# (keep the bootstrapped folder build/docker/rootfs).
set -uo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root" || exit 1
work=build/docker
base_tar=$work/bookworm-minbase.tar
base_image=localhost/cagebind-base
image=localhost/cagebind:test
venv=${CB_VENV:-$root/build/venv}

n=0 failed=0
ok() { n=$((n + 1)); echo "ok $n - $*"; }
fail() {
    n=$((n + 1)); failed=$((failed + 1))
    echo "not ok $n - $1"
    [ -n "${2:-}" ] && printf '%s\n' "$2" | head -n 30 | sed 's/^/# /'
    return 0
}
check() { # description, command...
    local d=$1; shift
    if "$@"; then ok "$d"; else fail "$d"; return 1; fi
}
finish() {
    echo "1..$n"
    echo "docker: $((n - failed)) passed, $failed failed"
    [ "$failed" -eq 0 ]
    exit
}
# A step that cannot run: a failure under CI, a skip outside it.
unavailable() {
    if [ "${CI:-}" = true ]; then
        fail "$1"
        finish
    fi
    echo "docker: skipped ($1)"
    exit 0
}
step() { echo "# $(date -u +%H:%M:%S) $*"; }

missing=()
for t in podman debootstrap chroot mount umount curl shellcheck systemd-analyze; do
    command -v "$t" >/dev/null || missing+=("$t")
done
[ -x "$venv/bin/hadolint" ] || missing+=("hadolint (in $venv)")
/usr/bin/python3 -c 'import yaml' 2>/dev/null || missing+=(python3-yaml)
[ "${#missing[@]}" -eq 0 ] || unavailable "missing ${missing[*]}: scripts/deps.sh --test"
[ "$(id -u)" -eq 0 ] || unavailable "debootstrap, podman's storage and chroot need root"

t_all=$SECONDS
mkdir -p "$work"
mnt="" daemon_pid="" binds=() tmp=$(mktemp -d)
# shellcheck disable=SC2317 # called by the trap
cleanup() {
    if [ -n "$daemon_pid" ]; then
        kill "$daemon_pid" 2>/dev/null && wait "$daemon_pid" 2>/dev/null
    fi
    local i
    for ((i = ${#binds[@]} - 1; i >= 0; i--)); do
        umount -R "${binds[i]}" 2>/dev/null || umount -lR "${binds[i]}" 2>/dev/null
    done
    [ -n "$mnt" ] && podman image unmount "$image" >/dev/null 2>&1
    rm -rf "$tmp"
}
trap cleanup EXIT

# --- 1. lint
out=$("$venv/bin/hadolint" docker/Dockerfile 2>&1)
check "hadolint finds nothing in docker/Dockerfile" [ -z "$out" ] || printf '%s\n' "$out" | sed 's/^/# /'
out=$(shellcheck docker/*.sh scripts/docker-test.sh 2>&1)
check "shellcheck finds nothing in docker/*.sh" [ -z "$out" ] || printf '%s\n' "$out" | head -n 20 | sed 's/^/# /'

# The compose file mounts the volume and the secret where the image expects
# them; the systemd unit passes systemd-analyze verify (below, once the
# image's cagebindd can stand in for the installed one) and its hardening.
out=$(/usr/bin/python3 - docker/compose.yaml 2>&1 <<'PY'
import sys, yaml
svc = yaml.safe_load(open(sys.argv[1]))["services"]["cagebindd"]
assert any(str(v).endswith(":/var/lib/cagebind") for v in svc["volumes"]), svc["volumes"]
assert "cagebind-tokens" in svc["secrets"], svc["secrets"]
assert all(str(p).startswith("127.0.0.1:") for p in svc["ports"]), svc["ports"]
PY
)
check "docker/compose.yaml: the volume, the token secret, a loopback port" [ -z "$out" ] ||
    printf '%s\n' "$out" | tail -n 3 | sed 's/^/# /'
sec=$(systemd-analyze security --offline=true docker/cagebindd.service 2>/dev/null |
    sed -n 's/^.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
check "docker/cagebindd.service: systemd-analyze security rates it ${sec:-?} (at most 2.0)" \
    awk -v s="${sec:-99}" 'BEGIN {exit !(s <= 2.0)}'

# --- 2. the base image
t0=$SECONDS
# Without the tarball (a fresh clone, make clean), an imported base is used
# as it is: importing it again would give it a new id and so rebuild every
# layer. CB_DOCKER_FRESH=1 bootstraps anew.
[ "${CB_DOCKER_FRESH:-}" = 1 ] && rm -f "$base_tar" "$work/base.imported"
if [ ! -s "$base_tar" ] && [ "${CB_DOCKER_FRESH:-}" != 1 ] && podman image exists "$base_image"; then
    echo "# using the imported $base_image (CB_DOCKER_FRESH=1 bootstraps anew)"
elif [ ! -s "$base_tar" ]; then
    step "debootstrap --variant=minbase bookworm"
    rm -rf "$work/rootfs"
    if ! debootstrap --variant=minbase bookworm "$work/rootfs" ${CB_DEBIAN_MIRROR:+"$CB_DEBIAN_MIRROR"} \
        >"$work/debootstrap.log" 2>&1; then
        fail "debootstrap --variant=minbase bookworm" "$(tail -n 20 "$work/debootstrap.log")"
        finish
    fi
    # As Debian's slim images: no package cache, no package lists (each
    # stage's scripts/deps.sh runs apt-get update before it installs).
    rm -rf "$work/rootfs/var/cache/apt/archives/"*.deb "$work/rootfs/var/lib/apt/lists/"*
    tar -C "$work/rootfs" --numeric-owner -cf "$base_tar.tmp" . && mv "$base_tar.tmp" "$base_tar"
    [ "${CB_DOCKER_KEEP:-}" = 1 ] || rm -rf "$work/rootfs"
fi
# Imported again when the tarball is newer than the image made from it.
if ! podman image exists "$base_image" ||
    { [ -s "$base_tar" ] && [ "$base_tar" -nt "$work/base.imported" ]; }; then
    step "podman import $base_tar $base_image"
    if ! podman import "$base_tar" "$base_image" >"$work/import.log" 2>&1; then
        fail "podman import of the debootstrapped base" "$(tail -n 20 "$work/import.log")"
        finish
    fi
    touch "$work/base.imported"
fi
ok "a Debian 12 minbase image $base_image ($((SECONDS - t0)) s)"

# --- 3. the image
t0=$SECONDS
step "podman build --isolation chroot"
# The build stage is tagged too, so that removing the untagged images of
# earlier builds (about 2.8 GB each) keeps its layers: podman's cache.
build_args=(--isolation chroot --format docker --layers --build-arg BASE="$base_image"
    -f docker/Dockerfile)
if ! { podman build "${build_args[@]}" --target build -t "${image%:*}:build" . &&
    podman build "${build_args[@]}" -t "$image" .; } >"$work/build.log" 2>&1; then
    fail "podman build --isolation chroot of docker/Dockerfile" "$(tail -n 30 "$work/build.log")"
    finish
fi
podman image prune -f >/dev/null 2>&1
ok "podman build of docker/Dockerfile ($((SECONDS - t0)) s)"
size=$(podman image inspect --format '{{.Size}}' "$image")
echo "# image size: $((size / 1000000)) MB"

# --- 4. its configuration
cfg() { podman image inspect --format "$1" "$image"; }
user=$(cfg '{{.Config.User}}')
check "the image runs as a numeric non-root user (USER $user)" \
    sh -c "case '$user' in ''|0|0:*|root*) exit 1;; [0-9]*) exit 0;; *) exit 1;; esac"
check "the image declares the volume /var/lib/cagebind" \
    sh -c "podman image inspect --format '{{json .Config.Volumes}}' '$image' | grep -q '\"/var/lib/cagebind\"'"
check "the image exposes 8080/tcp" \
    sh -c "podman image inspect --format '{{json .Config.ExposedPorts}}' '$image' | grep -q '\"8080/tcp\"'"
hc=$(cfg '{{json .Config.Healthcheck}}')
check "the image has a HEALTHCHECK (docker format kept it)" \
    sh -c "printf '%s' '$hc' | grep -q '/usr/local/lib/cagebind/healthcheck'"
mapfile -t envs < <(cfg '{{range .Config.Env}}{{.}}{{"\n"}}{{end}}' | sed '/^$/d')
mapfile -t entry < <(cfg '{{range .Config.Entrypoint}}{{.}}{{"\n"}}{{end}}' | sed '/^$/d')

if ! mnt=$(podman image mount "$image" 2>"$tmp/mount.err"); then
    mnt=""
    fail "podman image mount" "$(cat "$tmp/mount.err")"
    finish
fi
in_image() { chroot "$mnt" /usr/bin/env -i "${envs[@]}" "$@"; }
out=$(in_image /bin/sh -c 'ldd /usr/local/bin/cagebindd /usr/local/bin/cagebind' 2>&1)
check "every library of cagebindd and cagebind is in the runtime stage" \
    sh -c "! printf '%s\n' \"\$1\" | grep -q 'not found'" _ "$out" ||
    printf '%s\n' "$out" | grep 'not found' | sed 's/^/# /'
# PoCL compiles kernels with clang at run time, so clang and the headers it
# needs are in the runtime stage; what scripts/deps.sh installs to build
# cagebind, and the runtime tier does not, must not be.
mapfile -t build_only < <(comm -23 <(bash scripts/deps.sh --print | sort -u) \
    <(bash scripts/deps.sh --print --runtime | sort -u))
# shellcheck disable=SC2016 # dpkg-query's own format
have=$(in_image dpkg-query -W -f '${db:Status-Abbrev} ${Package}\n' "${build_only[@]}" 2>/dev/null |
    awk '$1 == "ii" {print $2}' | tr '\n' ' ')
check "the runtime stage has none of the ${#build_only[@]} build-only packages${have:+ (has $have)}" \
    sh -c "[ ${#build_only[@]} -gt 0 ] && [ -z '$have' ]"
check "the runtime stage has no make and no gcc" \
    sh -c "[ ! -e '$mnt/usr/bin/make' ] && [ ! -e '$mnt/usr/bin/gcc' ]"
sed "s|/usr/local/bin/cagebindd|$mnt/usr/local/bin/cagebindd|" docker/cagebindd.service \
    >"$tmp/cagebindd.service"
out=$(systemd-analyze verify --man=no "$tmp/cagebindd.service" 2>&1)
check "docker/cagebindd.service passes systemd-analyze verify" [ -z "$out" ] ||
    printf '%s\n' "$out" | head -n 5 | sed 's/^/# /'
out=$(in_image /usr/local/bin/cagebind version 2>&1)
check "the image's cagebind runs (${out%%$'\n'*})" [ -n "$out" ]

# --- 5. the daemon from the image, under chroot
vol=$tmp/volume
mkdir -p "$vol" "$tmp/tmpdir"
uid=${user%%:*} gid=${user#*:}
[ "$gid" = "$user" ] && gid=$uid
chown "$uid:$gid" "$vol"
chmod 1777 "$tmp/tmpdir"
bind() { # source, target in the image, [ro]
    mount --rbind "$1" "$mnt$2" && mount --make-rslave "$mnt$2" && binds+=("$mnt$2") &&
        if [ "${3:-}" = ro ]; then mount -o remount,bind,ro "$mnt$2"; fi
}
for b in /proc /sys /dev; do
    bind "$b" "$b" || { fail "bind $b into the image" "mount --rbind $b refused"; finish; }
done
bind "$vol" /var/lib/cagebind || { fail "bind the volume"; finish; }
bind "$tmp/tmpdir" /tmp || { fail "bind /tmp"; finish; }
as_user=(/usr/bin/setpriv "--reuid=$uid" "--regid=$gid" --clear-groups --inh-caps=-all
    --bounding-set=-all --no-new-privs)

check "the image names NVIDIA's OpenCL library for the loader (docker run --gpus)" \
    grep -qx libnvidia-opencl.so.1 "$mnt/etc/OpenCL/vendors/nvidia.icd"
out=$(in_image "${as_user[@]}" clinfo -l 2>&1)
check "clinfo in the image lists PoCL's CPU device" grep -qi 'portable computing language' <<<"$out" ||
    printf '%s\n' "$out" | head -n 5 | sed 's/^/# /'

out=$(in_image CAGEBIND_LISTEN=0.0.0.0:8080 "${as_user[@]}" "${entry[@]}" 2>&1)
rc=$?
check "the entry point refuses 0.0.0.0 without a token file, naming the remedy" \
    sh -c "[ $rc = 2 ] && printf '%s' \"\$1\" | grep -q 'CAGEBIND_INSECURE_NO_AUTH'" _ "$out"

# start_image_daemon [VAR=value...]: the image's entry point on 127.0.0.1:0;
# sets url and daemon_pid. Not through in_image: $! must be the daemon
# itself (chroot, env, setpriv and the entry point each exec the next).
start_image_daemon() {
    : >"$tmp/daemon.out"
    chroot "$mnt" /usr/bin/env -i "${envs[@]}" CAGEBIND_LISTEN=127.0.0.1:0 "$@" "${as_user[@]}" \
        "${entry[@]}" >"$tmp/daemon.out" 2>>"$work/daemon.log" &
    daemon_pid=$!
    url=""
    for _ in $(seq 1 150); do
        url=$(sed -n 's/^listening on //p' "$tmp/daemon.out")
        [ -n "$url" ] && return 0
        kill -0 "$daemon_pid" 2>/dev/null || return 1
        sleep 0.1
    done
    return 1
}
stop_image_daemon() { # sets rc (the exit status) and stopped (1: within 10 s)
    kill -TERM "$daemon_pid"
    stopped=0
    for _ in $(seq 1 100); do
        kill -0 "$daemon_pid" 2>/dev/null || { stopped=1; break; }
        sleep 0.1
    done
    wait "$daemon_pid" 2>/dev/null
    rc=$?
    daemon_pid=""
}

step "cagebindd from the image on 127.0.0.1:0"
: >"$work/daemon.log"
if ! start_image_daemon; then
    fail "the image's daemon starts under chroot" "$(tail -n 20 "$work/daemon.log")"
    finish
fi
ok "the image's daemon starts under chroot ($url)"
duid=$(awk '/^Uid:/ {print $2}' "/proc/$daemon_pid/status" 2>/dev/null)
check "it runs as uid $uid, not root" [ "$duid" = "$uid" ]
port=${url##*:}
ready=0
for _ in $(seq 1 300); do
    if in_image CAGEBIND_LISTEN="127.0.0.1:$port" "${as_user[@]}" /usr/local/lib/cagebind/healthcheck \
        2>/dev/null; then
        ready=1
        break
    fi
    sleep 0.2
done
check "the image's HEALTHCHECK passes once the daemon is ready" [ "$ready" = 1 ]
readyz=$(curl -s "$url/readyz")
echo "# readyz: $readyz"
check "/readyz: the image's OpenCL stack (ICD loader, PoCL) is the engine, no fallback" \
    sh -c "printf '%s' \"\$1\" | grep -q '\"engine\":\"opencl' && printf '%s' \"\$1\" | grep -q '\"fallback\":false'" \
    _ "$readyz"

step "tests/smoke.sh $url"
bash tests/smoke.sh "$url" >"$work/smoke.log" 2>&1
src=$?
sp=$(grep -cE '^ok ' "$work/smoke.log")
sf=$(grep -cE '^not ok ' "$work/smoke.log")
check "tests/smoke.sh passes against the image's daemon ($sp passed, $sf failed)" \
    sh -c "[ $src = 0 ] && [ $sf = 0 ] && [ $sp -gt 0 ]" || grep -A2 '^not ok' "$work/smoke.log" | sed 's/^/# /'
bad=$(find "$vol" ! -uid "$uid" -print -quit)
check "the store is in the volume, every file owned by uid $uid" \
    sh -c "[ -d '$vol/data' ] && [ -n \"\$(ls -A '$vol/data')\" ] && [ -z '$bad' ]" || echo "# not owned: $bad"

stop_image_daemon
check "SIGTERM stops it within 10 s, exit status 0 (got $rc)" sh -c "[ $stopped = 1 ] && [ $rc = 0 ]"

# The token file, as the entry point hands it over: with a daemon that has
# --tokens, a token made by the image's `token add` opens the API and no
# token gets 401; with one that has not, the start is refused.
tokens=/var/lib/cagebind/tokens
# The help is read whole first: grep -q stops at the first match, and under
# pipefail the writer's SIGPIPE would fail the test.
help=$(in_image /usr/local/bin/cagebindd --help 2>&1)
if grep -qE -- '^ +--tokens ' <<<"$help"; then
    out=$(in_image "${as_user[@]}" "${entry[@]}" token add --tokens "$tokens" ci --role admin 2>>"$work/daemon.log")
    tok=$(printf '%s\n' "$out" | awk 'NF {t = $NF} END {print t}')
    if [ -n "$tok" ] && start_image_daemon CAGEBIND_TOKENS="$tokens"; then
        c1=$(curl -s -o /dev/null -w '%{http_code}' "$url/v1/meshes")
        c2=$(curl -s -o /dev/null -w '%{http_code}' -H "Authorization: Bearer $tok" "$url/v1/meshes")
        check "with the token file mounted, no token is 401 ($c1) and the token opens the API ($c2)" \
            sh -c "[ '$c1' = 401 ] && [ '$c2' = 200 ]"
        stop_image_daemon
    else
        fail "token add in the image, then the daemon with --tokens" "$(tail -n 5 "$work/daemon.log")"
    fi
else
    echo "# this cagebindd has no --tokens: a mounted token file must stop the start"
    echo x >"$vol/tokens"
    out=$(in_image CAGEBIND_TOKENS="$tokens" CAGEBIND_LISTEN=127.0.0.1:0 "${as_user[@]}" "${entry[@]}" 2>&1)
    rc=$?
    check "a token file this daemon cannot use stops the start (status $rc)" \
        sh -c "[ $rc = 2 ] && printf '%s' \"\$1\" | grep -q 'not starting without authentication'" _ "$out"
fi

echo "# docker-test: $((SECONDS - t_all)) s"
finish
