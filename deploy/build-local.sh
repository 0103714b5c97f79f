#!/usr/bin/env bash
# Build deploy/Dockerfile where there is no Docker engine and no image registry (as here and in CI),
# then smoke-test the image: buildah builds it, `buildah run --isolation chroot` runs it (`podman run`
# does not work on these machines), on the host network.
#
# usage: deploy/build-local.sh [--rebuild-base] [--no-smoke]
#
# 1. The base: Debian bookworm (minbase) with python3 (3.11) and python3-venv, made with debootstrap
#    from the Debian mirror apt uses, imported as $FORCEGRASP_BASE_IMAGE. Made once, then reused
#    (--rebuild-base makes it again).
# 2. The wheelhouse: `pip download` from PyPI, by the base's Python in a container of the base, of
#    torch, the server extra and the build requirements into $FORCEGRASP_BUILD_CACHE/wheels; only
#    what is missing is downloaded. (A pip cache would not do: the proxy here sends no caching
#    headers. PIP_CERT, where set, is the CA bundle pip trusts, mounted read-only.)
# 3. The image: `buildah bud` of deploy/Dockerfile with --build-arg BASE=<that base>. torch is the
#    CPU wheel in $PIP_FIND_LINKS (default /opt/wheels) and the rest comes from the wheelhouse, both
#    mounted read-only into the build; pip runs there with --no-index.
# 4. The smoke test, in a container of the image: the image's ENTRYPOINT + CMD (`forcegrasp serve`,
#    its --host/--port set to 127.0.0.1 and a free port), wait for /v1/ready, POST a mesh to
#    /v1/grasps, run the image's HEALTHCHECK command, SIGTERM (what `docker stop` sends), and check
#    that it exits 0 with nothing left running.
# It prints the build time and the image size. Running it again rebuilds the image (the base and the
# wheelhouse are reused), replaces the previous one and removes what the previous run left.
#
# Needs root, buildah, podman and debootstrap (apt-get install -y buildah podman debootstrap).
# environment:
#   FORCEGRASP_IMAGE         image to build (default localhost/forcegrasp:cpu)
#   FORCEGRASP_BASE_IMAGE    the base (default localhost/forcegrasp-base:bookworm-py3.11)
#   FORCEGRASP_BUILD_CACHE   logs, wheelhouse (default /var/cache/forcegrasp-build)
#   FORCEGRASP_DEBIAN_MIRROR Debian mirror for debootstrap (default: the one apt is configured with)
#   FORCEGRASP_BUILD_NICE    niceness of the build (default 10: the machine is shared)
#   PIP_FIND_LINKS           folder holding the torch CPU wheel (default /opt/wheels)
#   PYTHON                   a Python 3.11 for the helper deploy/local_image.py (default python3)
#   PIP_CERT                 CA bundle pip must trust (a TLS-intercepting proxy's), if any
set -euo pipefail
cd "$(dirname "$0")/.."

IMAGE=${FORCEGRASP_IMAGE:-localhost/forcegrasp:cpu}
BASE=${FORCEGRASP_BASE_IMAGE:-localhost/forcegrasp-base:bookworm-py3.11}
CACHE=${FORCEGRASP_BUILD_CACHE:-/var/cache/forcegrasp-build}
NICE=${FORCEGRASP_BUILD_NICE:-10}
WHEELS=${PIP_FIND_LINKS:-/opt/wheels}
WHEELS=${WHEELS%% *} # PIP_FIND_LINKS may list several places: the first is the wheel folder
S=(--storage-driver vfs)
REBUILD_BASE=0
SMOKE=1
for arg in "$@"; do
  case $arg in
    --rebuild-base) REBUILD_BASE=1 ;;
    --no-smoke) SMOKE=0 ;;
    -h | --help) sed -n '2,/^set -euo/p' "$0" | sed '$d; s/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-local.sh: unknown argument $arg (see --help)" >&2; exit 2 ;;
  esac
done

say() { echo "== build-local: $*" >&2; }
die() { echo "build-local.sh: $*" >&2; exit 1; }
tail_log() { echo "--- last lines of $1:" >&2; tail -n "${2:-40}" "$1" >&2; }

[ "$(id -u)" = 0 ] || die "needs root (buildah with the vfs driver and chroot isolation)"
for tool in buildah podman debootstrap; do
  command -v "$tool" >/dev/null 2>&1 \
    || die "$tool not found: apt-get install -y buildah podman debootstrap"
done
PYTHON=${PYTHON:-python3}
"$PYTHON" -c 'import sys; assert sys.version_info[:2] == (3, 11)' 2>/dev/null \
  || die "$PYTHON is not Python 3.11 (set PYTHON)"
[ -d "$WHEELS" ] || die "no wheel folder $WHEELS (set PIP_FIND_LINKS to the folder with torch's CPU wheel)"
mkdir -p "$CACHE/wheels"
# One build at a time on this machine (whatever their cache folder): they share the storage; and
# none while a test uses the image (tests/test_deploy_image.py holds this lock shared).
LOCK=/tmp/forcegrasp-build-local.lock
exec 9>"$LOCK"
flock -w 3600 9 || die "another build-local.sh holds $LOCK"
# What a killed run left (none is running: we hold the lock): build containers on the base, smoke
# test containers (forcegrasp-local-*).
buildah "${S[@]}" containers --format '{{.ContainerName}} {{.ImageName}}' 2>/dev/null \
  | while read -r name from; do
    case "$name $from" in
      forcegrasp-local-* | *" $BASE") buildah "${S[@]}" rm "$name" >/dev/null 2>&1 || true ;;
    esac
  done

# --- 1. the base -----------------------------------------------------------------------------------
debian_mirror() {
  if [ -n "${FORCEGRASP_DEBIAN_MIRROR:-}" ]; then echo "$FORCEGRASP_DEBIAN_MIRROR"; return; fi
  local uri=""
  # deb822 (.sources): the URIs of the stanza whose Suites has "bookworm" itself
  uri=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '
    /^[ \t]*$/ {u = ""} /^URIs:/ {u = $2}
    /^Suites:/ && u != "" { for (i = 2; i <= NF; i++) if ($i == "bookworm") { print u; exit } }')
  if [ -z "$uri" ]; then # one-line format: deb [opts] URI bookworm ...
    uri=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null | awk '
      $1 == "deb" { for (i = 2; i < NF; i++) if ($(i + 1) == "bookworm" && $i ~ /^https?:/) { print $i; exit } }')
  fi
  echo "${uri:-http://deb.debian.org/debian}"
}

image_exists() { buildah "${S[@]}" inspect --type image "$1" >/dev/null 2>&1; }
image_id() { podman "${S[@]}" image inspect --format '{{.Id}}' "$1" 2>/dev/null || true; }

if [ "$REBUILD_BASE" = 1 ] || ! image_exists "$BASE"; then
  mirror=$(debian_mirror)
  say "making the base $BASE: debootstrap bookworm from $mirror (log $CACHE/debootstrap.log)"
  t0=$(date +%s)
  rootfs=$(mktemp -d "$CACHE/rootfs.XXXXXX")
  chmod 755 "$rootfs" # it becomes the image's /: mktemp's 0700 would lock the image's user out
  trap 'rm -rf "$rootfs"' EXIT
  nice -n "$NICE" debootstrap --variant=minbase --include=python3,python3-venv \
    bookworm "$rootfs" "$mirror" >"$CACHE/debootstrap.log" 2>&1 \
    || { tail_log "$CACHE/debootstrap.log"; die "debootstrap failed"; }
  # apt's downloads and lists stay out of the image (the Dockerfile runs apt-get update itself)
  rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/*
  "$rootfs/usr/bin/python3" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' \
    || die "the base's python3 is not 3.11"
  old_base=$(image_id "$BASE")
  tar -C "$rootfs" -c . | podman "${S[@]}" import --change ENV=LANG=C.UTF-8 - "$BASE" >/dev/null
  rm -rf "$rootfs"
  trap - EXIT
  # the previous base, if any, only if nothing uses it any more
  if [ -n "$old_base" ]; then buildah "${S[@]}" rmi "$old_base" >/dev/null 2>&1 || true; fi
  say "base made in $(($(date +%s) - t0)) s"
else
  say "base $BASE: cached (--rebuild-base to make it again)"
fi

# --- 2. the wheelhouse -----------------------------------------------------------------------------
say "wheelhouse $CACHE/wheels: pip download (log $CACHE/wheels.log)"
t0=$(date +%s)
mapfile -t reqs < <("$PYTHON" - <<'PY'
import tomllib
p = tomllib.load(open("pyproject.toml", "rb"))
for r in p["build-system"]["requires"] + p["project"]["dependencies"]:
    print(r)
for r in p["project"]["optional-dependencies"]["server"]:
    print(r)
PY
)
# pip of the base's own Python (3.11.2: dependency markers such as python_full_version < "3.11.3"
# must be evaluated for it, not for the host's), in a throwaway container of the base.
wctr=$(buildah "${S[@]}" from --pull=never --name "forcegrasp-local-wheels-$$" "$BASE")
cert=()
if [ -n "${PIP_CERT:-}" ] && [ -f "$PIP_CERT" ]; then # a TLS-intercepting proxy's CA (here)
  cert=(-v "$PIP_CERT:/run/forcegrasp-ca.crt:ro" -e PIP_CERT=/run/forcegrasp-ca.crt)
fi
nice -n "$NICE" buildah "${S[@]}" run --isolation chroot "${cert[@]}" \
  -v "$CACHE/wheels:/run/forcegrasp-wheels" -v "$WHEELS:$WHEELS:ro" "$wctr" -- \
  sh -c 'python3 -m venv /tmp/venv && /tmp/venv/bin/pip download --disable-pip-version-check \
    -d /run/forcegrasp-wheels --find-links "$0" "$@"' "$WHEELS" "${reqs[@]}" \
  >"$CACHE/wheels.log" 2>&1 || { tail_log "$CACHE/wheels.log"; buildah "${S[@]}" rm "$wctr" >/dev/null; die "pip download failed"; }
buildah "${S[@]}" rm "$wctr" >/dev/null
say "wheelhouse ready in $(($(date +%s) - t0)) s ($(du -sh "$CACHE/wheels" | cut -f1))"

# --- 3. the image ----------------------------------------------------------------------------------
old_image=$(image_id "$IMAGE")
say "building $IMAGE from deploy/Dockerfile (nice $NICE, log $CACHE/build.log)"
t0=$(date +%s)
# --format docker: the OCI image format has no HEALTHCHECK (buildah would drop it). The label says
# which source tree this is (tests/test_deploy_image.py skips an image built from another).
nice -n "$NICE" buildah "${S[@]}" bud --isolation chroot --format docker --pull=never \
  -f deploy/Dockerfile -t "$IMAGE" --label "org.forcegrasp.source-hash=$("$PYTHON" deploy/local_image.py source-hash)" \
  --build-arg BASE="$BASE" \
  --build-arg TORCH_PIP_ARGS="--find-links $WHEELS" \
  --build-arg PIP_ARGS="--no-index --find-links /run/forcegrasp-wheels" \
  -v "$WHEELS:$WHEELS:ro" -v "$CACHE/wheels:/run/forcegrasp-wheels:ro" \
  . >"$CACHE/build.log" 2>&1 \
  || { tail_log "$CACHE/build.log"; die "buildah bud failed"; }
build_s=$(($(date +%s) - t0))
new_image=$(image_id "$IMAGE")
if [ -n "$old_image" ] && [ "$old_image" != "$new_image" ]; then
  buildah "${S[@]}" rmi "$old_image" >/dev/null 2>&1 || true
fi
size_b=$(podman "${S[@]}" image inspect --format '{{.Size}}' "$IMAGE")
say "built $IMAGE in $build_s s; image size $((size_b / 1000000)) MB ($size_b bytes)"
echo "build_seconds=$build_s image_bytes=$size_b image=$IMAGE"

[ "$SMOKE" = 1 ] || exit 0

# --- 4. the smoke test -----------------------------------------------------------------------------
exec "$PYTHON" deploy/local_image.py smoke "$IMAGE"
