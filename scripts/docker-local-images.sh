#!/usr/bin/env bash
# Builds local stand-ins for the three public images the deployment starts from, for a machine
# whose docker engine reaches no image registry but whose apt reaches a Debian mirror:
#   paloc-local/debian:bookworm     debootstrap --variant=minbase of Debian 12
#   paloc-local/python:3.11         + Debian's python3.11 and venv (for docker/Dockerfile's BASE)
#   paloc-local/postgres:15         + Debian's postgresql, started like the official image
#   paloc-local/redis:7             + Debian's redis-server
# Images already present are kept, and the debootstrap tree is cached as a tarball in
# $PALOC_DOCKER_CACHE, so a second run takes seconds. Prints the variables that select them:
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

# one small Dockerfile each, from stdin (no context needed); apt reaches the mirror over the
# host network, as pip does in docker/Dockerfile
build() {
  local tag=$1
  have "$tag" && return 0
  log "building $tag"
  docker build --network host --build-arg "BASE=$DEBIAN" -t "$tag" -q - >/dev/null
}

build "$PYTHON" <<'EOF'
ARG BASE
FROM ${BASE}
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
       python3.11 python3.11-venv \
    && rm -rf /var/lib/apt/lists/*
CMD ["python3.11"]
EOF

# like the official postgres image: POSTGRES_USER/_PASSWORD/_DB create the cluster's first
# user and database on first start, data in /var/lib/postgresql/data, pg_isready on PATH
build "$POSTGRES" <<'EOF'
ARG BASE
FROM ${BASE}
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
       postgresql-15 gosu \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /var/lib/postgresql/data /var/run/postgresql \
    && chown -R postgres:postgres /var/lib/postgresql /var/run/postgresql \
    && printf '%s\n' \
      '#!/bin/bash' \
      'set -euo pipefail' \
      'export PATH=/usr/lib/postgresql/15/bin:$PATH PGDATA=/var/lib/postgresql/data' \
      'chown postgres:postgres "$PGDATA"' \
      'if [[ ! -s "$PGDATA/PG_VERSION" ]]; then' \
      '  gosu postgres initdb -U "$POSTGRES_USER" --pwfile=<(echo "$POSTGRES_PASSWORD") --auth-local=trust --auth-host=scram-sha-256 >/dev/null' \
      '  echo "listen_addresses = '"'"'*'"'"'" >> "$PGDATA/postgresql.conf"' \
      '  echo "host all all all scram-sha-256" >> "$PGDATA/pg_hba.conf"' \
      '  gosu postgres pg_ctl -w -o "-c listen_addresses=" start >/dev/null' \
      '  if [[ "$POSTGRES_DB" != postgres ]]; then' \
      '    gosu postgres psql -q -U "$POSTGRES_USER" -d postgres -c "CREATE DATABASE \"$POSTGRES_DB\""' \
      '  fi' \
      '  gosu postgres pg_ctl -w stop >/dev/null' \
      'fi' \
      'exec gosu postgres postgres "$@"' >/usr/local/bin/docker-entrypoint.sh \
    && chmod +x /usr/local/bin/docker-entrypoint.sh
ENV PATH=/usr/lib/postgresql/15/bin:$PATH POSTGRES_USER=postgres POSTGRES_DB=postgres
STOPSIGNAL SIGINT
ENTRYPOINT ["docker-entrypoint.sh"]
EOF

build "$REDIS" <<'EOF'
ARG BASE
FROM ${BASE}
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends redis-server \
    && rm -rf /var/lib/apt/lists/* \
    && mkdir -p /data && chown redis:redis /data \
    && printf '%s\n' \
      '#!/bin/sh' \
      '# as the official image: no protected mode (the compose network is the boundary)' \
      'if [ "$1" = redis-server ]; then shift; exec redis-server --protected-mode no "$@"; fi' \
      'exec "$@"' >/usr/local/bin/docker-entrypoint.sh \
    && chmod +x /usr/local/bin/docker-entrypoint.sh
WORKDIR /data
USER redis
ENTRYPOINT ["docker-entrypoint.sh"]
CMD ["redis-server"]
EOF

echo "PALOC_BASE_IMAGE=$PYTHON POSTGRES_IMAGE=$POSTGRES REDIS_IMAGE=$REDIS"
