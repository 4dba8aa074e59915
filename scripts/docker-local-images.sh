#!/usr/bin/env bash
# Builds local stand-ins for the three public images the deployment starts from, for a machine
# whose docker engine reaches no image registry but whose apt reaches a Debian mirror:
#   paloc-local/debian:bookworm     debootstrap --variant=minbase of Debian 12
#   paloc-local/python:3.11         + Debian's python3.11 and venv (for docker/Dockerfile's BASE)
#   paloc-local/postgres:15         + Debian's postgresql, started like the official image
#   paloc-local/redis:7             + Debian's redis-server
# The Debian base is imported once (its debootstrap tree cached as a tarball in
# $PALOC_DOCKER_CACHE); the others are rebuilt from docker/local/, all cache hits when
# nothing changed, so a second run takes seconds. Prints the variables that select them:
#   PALOC_BASE_IMAGE=... POSTGRES_IMAGE=... REDIS_IMAGE=...
# An admin with registry access needs none of this: the defaults are the official images.
set -euo pipefail
cd "$(dirname "$0")/.."

CACHE="${PALOC_DOCKER_CACHE:-/var/cache/paloc-docker}"
DEBIAN=paloc-local/debian:bookworm
PYTHON=paloc-local/python:3.11
POSTGRES=paloc-local/postgres:15
REDIS=paloc-local/redis:7

log() { echo "docker-local-images: $*" >&2; }
have() { docker image inspect "$1" >/dev/null 2>&1; }

# the Debian mirror apt is configured with (deb822 .sources first, then one-line lists)
apt_mirror() {
  local uri
  uri=$(grep -h -m1 -E '^URIs:.*/debian/?$' /etc/apt/sources.list.d/*.sources 2>/dev/null \
    | awk '{print $2}' | head -n 1 || true)
  if [[ -z "$uri" ]]; then
    uri=$(grep -h -E '^deb .*/debian/? bookworm' /etc/apt/sources.list /etc/apt/sources.list.d/*.list \
      2>/dev/null | awk '{print $2}' | head -n 1 || true)
  fi
  echo "${uri:-http://deb.debian.org/debian}"
}

if ! have "$DEBIAN"; then
  mkdir -p "$CACHE"
  tarball="$CACHE/debian-bookworm-minbase.tar"
  if [[ ! -s "$tarball" ]]; then
    command -v debootstrap >/dev/null || {
      echo "error: debootstrap is missing: apt-get install -y debootstrap" >&2
      exit 1
    }
    rootfs=$(mktemp -d "$CACHE/rootfs.XXXXXX")
    trap 'rm -rf "$rootfs"' EXIT
    mirror=$(apt_mirror)
    log "debootstrap bookworm from $mirror (about 2 min)"
    debootstrap --variant=minbase --include=ca-certificates bookworm "$rootfs" "$mirror" \
      >"$CACHE/debootstrap.log" 2>&1 || {
      echo "error: debootstrap failed, see $CACHE/debootstrap.log" >&2
      exit 1
    }
    # apt inside the image uses the same mirror; no downloaded lists are kept in the layer
    rm -rf "$rootfs"/var/lib/apt/lists/* "$rootfs"/var/cache/apt/archives/*.deb
    tar -C "$rootfs" -cf "$tarball.part" . && mv "$tarball.part" "$tarball"
    rm -rf "$rootfs"
    trap - EXIT
  fi
  log "importing $DEBIAN"
  docker import -c 'CMD ["bash"]' "$tarball" "$DEBIAN" >/dev/null
fi

# the recipes are docker/local/*.Dockerfile; a rebuild with nothing changed is all cache hits.
# apt reaches the mirror over the host network, as pip does in docker/Dockerfile.
build() {
  local tag=$1 name=$2
  log "building $tag"
  docker build --network host --build-arg "BASE=$DEBIAN" -f "docker/local/$name.Dockerfile" \
    -t "$tag" -q docker/local >/dev/null 2>"$CACHE/build-$name.log" || {
    echo "error: $tag did not build, see $CACHE/build-$name.log" >&2
    exit 1
  }
}
mkdir -p "$CACHE"
build "$PYTHON" python
build "$POSTGRES" postgres
build "$REDIS" redis

echo "PALOC_BASE_IMAGE=$PYTHON POSTGRES_IMAGE=$POSTGRES REDIS_IMAGE=$REDIS"
