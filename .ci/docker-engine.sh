#!/usr/bin/env bash
# Start a real Docker engine on a CI machine without an image registry, and make the local
# stand-ins the project's build needs (../shared/docker.md has the measured facts):
#   - dockerd with --iptables=false --ip-masq=false --bridge=none --storage-driver=vfs
#     (no default bridge; compose's user-defined networks and published ports still work)
#   - debian:bookworm     imported once from a debootstrap minbase rootfs
#   - python:3.11-slim-bookworm (also tagged python:3.11-slim): the Dockerfile's pinned base,
#     a stand-in built FROM debian:bookworm (Debian bookworm's python3, 3.11, in a venv)
# The router needs no stand-in: docker-compose.yml runs the project's own router
# (`soccer-host router`) from the project image.
#
# Idempotent: every step is skipped when its result exists (a running engine, an image).
# Exits 0 when `docker info` answers and both base images exist; otherwise exits non-zero
# with one line on stderr saying why ("docker-engine: <reason>").
#
#   .ci/docker-engine.sh              # set everything up (root; apt + debootstrap on first run)
#   .ci/docker-engine.sh --check      # only say whether an engine answers (no changes)
# Environment: DOCKERD_LOG (default /var/log/soccer-dockerd.log),
#              DOCKER_ENGINE_WAIT_S (default 60), DEBIAN_MIRROR (default: from apt sources).
set -uo pipefail

log() { echo "[docker-engine] $*" >&2; }
die() { echo "docker-engine: $*" >&2; exit 1; }

DOCKERD_LOG=${DOCKERD_LOG:-/var/log/soccer-dockerd.log}
WAIT_S=${DOCKER_ENGINE_WAIT_S:-60}

engine_up() { docker info >/dev/null 2>&1; }
have_image() { docker image inspect "$1" >/dev/null 2>&1; }

if [ "${1:-}" = "--check" ]; then
  command -v docker >/dev/null 2>&1 || die "no docker client installed"
  engine_up || die "no Docker engine answers (docker info failed)"
  exit 0
fi

# --- 1. packages --------------------------------------------------------------------
missing=()
command -v dockerd >/dev/null 2>&1 || missing+=(docker.io)
command -v docker-compose >/dev/null 2>&1 || docker compose version >/dev/null 2>&1 \
  || missing+=(docker-compose)
command -v debootstrap >/dev/null 2>&1 || missing+=(debootstrap)
if [ ${#missing[@]} -gt 0 ]; then
  if engine_up && [ "${missing[*]}" = "debootstrap" ] && have_image debian:bookworm; then
    :  # an engine that already has the base image needs no debootstrap
  else
    [ "$(id -u)" = 0 ] || die "need root to install ${missing[*]} (or start an engine yourself)"
    command -v apt-get >/dev/null 2>&1 || die "no apt-get to install ${missing[*]}"
    log "installing ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    { apt-get update -qq && apt-get install -y -qq "${missing[@]}"; } >/dev/null 2>&1 \
      || die "apt-get install ${missing[*]} failed"
  fi
fi
command -v docker >/dev/null 2>&1 || die "no docker client after install"

# --- 2. the engine ------------------------------------------------------------------
if engine_up; then
  log "engine already answers: $(docker version --format '{{.Server.Version}}' 2>/dev/null)"
else
  [ "$(id -u)" = 0 ] || die "no engine answers and starting dockerd needs root"
  command -v dockerd >/dev/null 2>&1 || die "no dockerd binary"
  if [ -S /var/run/docker.sock ] && ! pgrep -x dockerd >/dev/null 2>&1; then
    rm -f /var/run/docker.sock /var/run/docker.pid  # left over from a dead daemon
  fi
  started=""
  if ! pgrep -x dockerd >/dev/null 2>&1; then
    log "starting dockerd (log: $DOCKERD_LOG)"
    mkdir -p "$(dirname "$DOCKERD_LOG")"
    : >"$DOCKERD_LOG"
    started=yes
    # setsid + nohup: the daemon outlives this script and the CI step that ran it; every
    # inherited descriptor above 2 is closed first, so the daemon (and its containerd) do not
    # keep a caller's lock or pipe open for ever (e.g. `flock LOCK .ci/run` would never free)
    ( for fd in /proc/self/fd/*; do n=${fd##*/}; [ "$n" -gt 2 ] && eval "exec $n>&-"; done 2>/dev/null
      exec setsid nohup dockerd --iptables=false --ip-masq=false --bridge=none \
        --storage-driver=vfs >>"$DOCKERD_LOG" 2>&1 </dev/null ) &
  fi
  deadline=$((SECONDS + WAIT_S))
  until engine_up; do
    if [ $SECONDS -ge $deadline ]; then
      reason=""
      [ -n "$started" ] && reason=$(grep -E 'level=(fatal|error)' "$DOCKERD_LOG" 2>/dev/null \
        | tail -1 | sed -E 's/.*msg="?([^"]*).*/\1/' | cut -c1-200)
      [ -z "$started" ] && reason="a dockerd runs but does not answer on ${DOCKER_HOST:-/var/run/docker.sock}"
      die "dockerd did not answer within ${WAIT_S}s${reason:+: $reason}"
    fi
    if ! pgrep -x dockerd >/dev/null 2>&1; then
      reason=$(grep -E 'level=(fatal|error)' "$DOCKERD_LOG" 2>/dev/null | tail -1 \
        | sed -E 's/.*msg="?([^"]*).*/\1/' | cut -c1-200)
      die "dockerd exited${reason:+: $reason}"
    fi
    sleep 1
  done
  log "engine up: $(docker version --format '{{.Server.Version}}' 2>/dev/null)"
fi

# --- 3. debian:bookworm from debootstrap (once: a re-import voids every build cache) --
if have_image debian:bookworm; then
  log "debian:bookworm exists"
else
  [ "$(id -u)" = 0 ] || die "debootstrap needs root"
  command -v debootstrap >/dev/null 2>&1 || die "no debootstrap to make debian:bookworm"
  mirror=${DEBIAN_MIRROR:-}
  if [ -z "$mirror" ]; then
    # the first mirror apt really uses (a URIs:/deb line, not a comment)
    mirror=$(grep -rhE '^(URIs:|deb )' /etc/apt/sources.list /etc/apt/sources.list.d/ 2>/dev/null \
      | grep -oE 'https?://[^ ]+/debian/?$|https?://[^ ]+/debian ' | grep -v security | head -1 | tr -d ' ')
  fi
  mirror=${mirror:-http://deb.debian.org/debian}
  work=$(mktemp -d /var/tmp/soccer-rootfs.XXXXXX)
  log "debootstrap bookworm from $mirror (a few minutes)"
  debootstrap --variant=minbase bookworm "$work/rootfs" "$mirror" >"$work/debootstrap.log" 2>&1 \
    || die "debootstrap bookworm failed: $(tail -1 "$work/debootstrap.log" | cut -c1-200)"
  tar -C "$work/rootfs" -c . | docker import - debian:bookworm >/dev/null \
    || die "docker import of the bookworm rootfs failed"
  rm -rf "$work"
  log "debian:bookworm imported"
fi

# --- 4. python:3.11-slim-bookworm stand-in (Debian bookworm's python3, 3.11, in a venv) --
PY_IMAGE=python:3.11-slim-bookworm
if have_image "$PY_IMAGE"; then
  log "$PY_IMAGE exists"
elif have_image python:3.11-slim; then
  docker tag python:3.11-slim "$PY_IMAGE" || die "docker tag $PY_IMAGE failed"
  log "tagged python:3.11-slim as $PY_IMAGE"
else
  ctx=$(mktemp -d)
  # pip inside builds must trust what pip on this host trusts (e.g. an egress proxy's CA)
  bundle=${PIP_CERT:-${SSL_CERT_FILE:-/etc/ssl/certs/ca-certificates.crt}}
  [ -f "$bundle" ] || bundle=/etc/ssl/certs/ca-certificates.crt
cp "$bundle" "$ctx/host-ca.crt" 2>/dev/null || die "no CA bundle to give the python stand-in"
  cat >"$ctx/Dockerfile" <<'EOF'
FROM debian:bookworm
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      python3 python3-venv ca-certificates netbase tzdata \
 && rm -rf /var/lib/apt/lists/* && python3 -m venv /usr/local/python
COPY host-ca.crt /etc/ssl/certs/host-ca-bundle.crt
ENV PATH=/usr/local/python/bin:$PATH \
    PIP_CERT=/etc/ssl/certs/host-ca-bundle.crt \
    SSL_CERT_FILE=/etc/ssl/certs/host-ca-bundle.crt
EOF
  log "building the $PY_IMAGE stand-in"
  docker build -q --network host -t "$PY_IMAGE" -t python:3.11-slim "$ctx" >"$ctx/build.log" 2>&1 \
    || die "building the $PY_IMAGE stand-in failed: $(tail -1 "$ctx/build.log" | cut -c1-200)"
  rm -rf "$ctx"
  log "$PY_IMAGE built"
fi

compose=""
if docker compose version >/dev/null 2>&1; then compose="docker compose"
elif command -v docker-compose >/dev/null 2>&1; then compose="docker-compose"; fi
[ -n "$compose" ] || die "neither 'docker compose' nor 'docker-compose' is installed"
log "ready: engine $(docker version --format '{{.Server.Version}}' 2>/dev/null), compose: $compose"
exit 0
