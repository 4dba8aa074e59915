#!/usr/bin/env bash
# Installs everything (scripts/install.sh), checks the style (ruff check, ruff format --check)
# and the types (mypy), and runs the whole test suite.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m "not slow"`.
# The service tests marked postgres/redis need PostgreSQL (127.0.0.1:5432, database `test`)
# and Redis (127.0.0.1:6379): they are started here when installed but not running.
set -euo pipefail
cd "$(dirname "$0")/.."
# the browser tests drive Debian's chromium (never a downloaded browser); the deployment
# tests validate docker/compose.yaml with Debian's docker-compose (no docker engine needed)
PALOC_EXTRA_APT="chromium docker-compose" bash scripts/install.sh
export MPLBACKEND=Agg

# style and types first: under a minute, the suite half an hour
if ! .venv/bin/ruff check --quiet .; then
  echo "error: ruff check failed (see above; many are fixed by '.venv/bin/ruff check --fix')" >&2
  exit 1
fi
if ! .venv/bin/ruff format --check --quiet .; then
  echo "error: the files above are not formatted: run '.venv/bin/ruff format'" >&2
  exit 1
fi
# the packages mypy checks, and how strictly, are in pyproject.toml ([tool.mypy])
if ! .venv/bin/mypy; then
  echo "error: mypy found type errors (see above; '.venv/bin/mypy' runs the same check)" >&2
  exit 1
fi

start_postgres() {
  command -v pg_ctlcluster >/dev/null || return 0
  local version
  version=$(ls /etc/postgresql 2>/dev/null | head -n 1)
  [[ -n "$version" ]] || return 0
  if ! pg_isready -q -h 127.0.0.1 -p 5432 2>/dev/null; then
    echo "starting PostgreSQL $version"
    pg_ctlcluster --skip-systemctl-redirect "$version" main start || true
    for _ in $(seq 1 30); do pg_isready -q -h 127.0.0.1 -p 5432 && break; sleep 0.5; done
  fi
  # the tests connect as root or postgres over trust auth to database `test`
  if pg_isready -q -h 127.0.0.1 -p 5432; then
    local admin=(psql -h 127.0.0.1 -U postgres -d postgres -tAq)
    if [[ $("${admin[@]}" -c "SELECT 1 FROM pg_database WHERE datname='test'" 2>/dev/null) != 1 ]]; then
      "${admin[@]}" -c "CREATE DATABASE test" 2>/dev/null || true
    fi
  fi
}

start_redis() {
  command -v redis-server >/dev/null || return 0
  if ! redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1; then
    echo "starting Redis"
    mkdir -p /var/lib/redis /var/log/redis
    redis-server --daemonize yes --bind 127.0.0.1 -::1 --port 6379 --save "" \
      --appendonly no --dir /var/lib/redis --logfile /var/log/redis/ci.log
    for _ in $(seq 1 30); do redis-cli -h 127.0.0.1 -p 6379 ping >/dev/null 2>&1 && break; sleep 0.2; done
  fi
}

start_postgres
start_redis
# one test file per worker process (module fixtures are built once per file); PALOC_TEST_WORKERS=0
# runs everything in this process
exec .venv/bin/python -m pytest -n "${PALOC_TEST_WORKERS:-auto}" --dist loadfile "$@"
