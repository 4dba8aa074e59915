#!/usr/bin/env bash
# Runs a command with a docker engine: the running one, or a dockerd started here (as root,
# without iptables and the default bridge, which this kind of VM lacks) and stopped again at
# the end, whatever the command did. Where no engine can start, prints one line saying why and
# exits 0: the deployment check is then skipped, not failed.
#   bash scripts/with-docker.sh bash scripts/deploy-check.sh
set -euo pipefail

[[ $# -gt 0 ]] || { echo "usage: with-docker.sh COMMAND [ARG...]" >&2; exit 2; }

skip() {
  echo "docker deployment check skipped: $*"
  exit 0
}

if docker info >/dev/null 2>&1; then
  exec "$@"
fi
command -v dockerd >/dev/null || skip "no docker engine running and no dockerd (apt-get install docker.io)"
[[ $(id -u) -eq 0 ]] || skip "no docker engine running, and starting dockerd needs root"

state=$(mktemp -d /tmp/paloc-dockerd.XXXXXX)
dockerd --iptables=false --ip6tables=false --bridge=none \
  --exec-root "$state/exec" --pidfile "$state/dockerd.pid" >"$state/dockerd.log" 2>&1 &
dockerd_pid=$!

stop_dockerd() {
  # containers the command left behind would keep dockerd's shutdown waiting: remove them first
  local left
  left=$(docker ps -aq 2>/dev/null || true)
  [[ -z "$left" ]] || docker rm -f $left >/dev/null 2>&1 || true
  kill -TERM "$dockerd_pid" 2>/dev/null || true
  for _ in $(seq 1 60); do kill -0 "$dockerd_pid" 2>/dev/null || break; sleep 0.5; done
  kill -KILL "$dockerd_pid" 2>/dev/null || true
  wait "$dockerd_pid" 2>/dev/null || true
  # dockerd can leave its network namespace mounted under the exec root; unmount it first,
  # and never let the clean-up decide the command's exit status
  umount "$state/exec/netns/default" 2>/dev/null || true
  rm -rf "$state" 2>/dev/null || echo "with-docker: $state left behind (a mount is busy)"
}
trap stop_dockerd EXIT
# a CI timeout or ^C still stops dockerd: the EXIT trap runs on these exits too
trap 'exit 130' INT
trap 'exit 143' TERM HUP

for _ in $(seq 1 60); do
  docker info >/dev/null 2>&1 && break
  if ! kill -0 "$dockerd_pid" 2>/dev/null; then
    reason=$(grep -m1 -i -E 'error|failed' "$state/dockerd.log" || echo "see its log")
    skip "dockerd did not start: ${reason:0:200}"
  fi
  sleep 0.5
done
docker info >/dev/null 2>&1 || skip "dockerd did not answer within 30 s"
echo "started dockerd (pid $dockerd_pid) for this command; it is stopped at the end"
"$@"
