#!/usr/bin/env bash
# The deployment built and run for real: builds docker/Dockerfile, starts docker/compose.yaml
# with PostgreSQL, Redis and three workers, and runs tests/deploy/test_deploy_docker.py against
# it (faults, restarts, volumes; see that file), then removes every container, network and
# volume it made. Prints the build time, the image size and what the check measured.
#
#   bash scripts/deploy-check.sh
#
# Needs a docker engine: the running one, else a dockerd started (and stopped) for the check by
# scripts/with-docker.sh; where none can start it prints why and exits 0. Where no image
# registry is reachable, the base images are built from Debian packages first
# (scripts/docker-local-images.sh). Kept between runs: the images and BuildKit's pip cache
# (in docker's data root) and the Debian base tarball (PALOC_DOCKER_CACHE).
set -euo pipefail
cd "$(dirname "$0")/.."

# the engine and the tools, from Debian where missing (PALOC_SKIP_APT=1: never)
missing=()
for tool in dockerd:docker.io docker-compose:docker-compose debootstrap:debootstrap; do
  command -v "${tool%%:*}" >/dev/null || missing+=("${tool#*:}")
done
if [[ ${#missing[@]} -gt 0 && "${PALOC_SKIP_APT:-0}" != 1 && $(id -u) -eq 0 ]] \
  && command -v apt-get >/dev/null; then
  echo "installing ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${missing[@]}" \
    >/tmp/paloc-deploy-apt.log 2>&1 || echo "apt-get install ${missing[*]} failed (/tmp/paloc-deploy-apt.log)"
fi

if ! docker info >/dev/null 2>&1 && [[ "${PALOC_WITH_DOCKER:-}" != 1 ]]; then
  PALOC_WITH_DOCKER=1 exec bash scripts/with-docker.sh bash scripts/deploy-check.sh "$@"
fi

IMAGE="${PALOC_IMAGE:-paloc-gt:latest}"
check_started=$(date +%s)
load_before=$(uptime)

# the test side: the package (for the client and the simulator) and docker-compose
if [[ ! -x .venv/bin/paloc ]] || ! command -v docker-compose >/dev/null; then
  PALOC_EXTRA_APT="docker-compose debootstrap" bash scripts/install.sh
fi

# base images: the public ones where a registry answers, else local stand-ins
registry_images=("python:3.11-slim-bookworm" "postgres:16-bookworm" "redis:7-bookworm")
public=1
for image in "${registry_images[@]}"; do
  docker image inspect "$image" >/dev/null 2>&1 && continue
  if ! timeout 300 docker pull -q "$image" >/dev/null 2>&1; then
    public=0
    break
  fi
done
if [[ $public == 1 ]]; then
  export PALOC_BASE_IMAGE=python:3.11-slim-bookworm POSTGRES_IMAGE=postgres:16-bookworm \
    REDIS_IMAGE=redis:7-bookworm
else
  echo "no image registry reachable: local base images from Debian packages"
  started=$(date +%s)
  variables=$(bash scripts/docker-local-images.sh)
  export ${variables?}
  echo "local base images ready in $(($(date +%s) - started)) s: $variables"
fi

# BuildKit (the Dockerfile's cache and secret mounts): buildx where installed, else the first
# docker client on PATH that still has BuildKit built in (before 23.0)
build_with() {
  local client
  for client in $(type -ap docker); do
    if "$client" buildx version >/dev/null 2>&1; then
      echo "$client buildx build --load"
      return
    fi
    local major
    major=$("$client" version --format '{{.Client.Version}}' 2>/dev/null | cut -d. -f1 || true)
    if [[ "$major" =~ ^[0-9]+$ ]] && ((major < 23)); then
      echo "env DOCKER_BUILDKIT=1 $client build"
      return
    fi
  done
  echo "error: no docker client with BuildKit (install docker-buildx)" >&2
  return 1
}
read -r -a build <<<"$(build_with)"

# pip reaches the index through this machine's CA bundle where pip is configured with one
cert="${PIP_CERT:-$(.venv/bin/python -m pip config get global.cert 2>/dev/null || true)}"
secret=()
[[ -n "$cert" && -s "$cert" ]] && secret=(--secret "id=pip-cert,src=$cert")

# this run's files (build log, report, pytest's directory), removed at the end unless it failed
work=$(mktemp -d /tmp/paloc-deploy-check.XXXXXX)
report="$work/report.txt"

echo "building $IMAGE from $PALOC_BASE_IMAGE"
started=$(date +%s)
if ! "${build[@]}" --network host --progress plain "${secret[@]}" \
  --build-arg "BASE=$PALOC_BASE_IMAGE" -f docker/Dockerfile -t "$IMAGE" . >"$work/build.log" 2>&1; then
  tail -n 30 "$work/build.log" >&2
  echo "error: the image did not build (log above, whole in $work/build.log)" >&2
  exit 1
fi
build_seconds=$(($(date +%s) - started))
docker image prune -f >/dev/null # the previous build's layers, now untagged
size=$(docker image inspect --format '{{.Size}}' "$IMAGE")

{
  echo "$(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
  echo "load before: $load_before"
  echo "image $IMAGE built in $build_seconds s from $PALOC_BASE_IMAGE: $((size / 1000000)) MB"
} >"$report"
cat "$report"

PALOC_DOCKER_TESTS=1 PALOC_IMAGE="$IMAGE" PALOC_DEPLOY_REPORT="$report" MPLBACKEND=Agg \
  .venv/bin/python -m pytest -p no:cacheprovider -n 0 -q -s -m docker --basetemp "$work/pytest" \
  tests/deploy/test_deploy_docker.py

echo "load after: $(uptime)" | tee -a "$report"
echo "deploy check passed in $(($(date +%s) - check_started)) s" | tee -a "$report"
echo "--- report"
cat "$report"
rm -rf "$work"
