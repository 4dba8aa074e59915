#!/bin/bash
# As the official image's entrypoint: on first start (empty data directory) create the cluster
# (UTF-8) with POSTGRES_USER as superuser (password POSTGRES_PASSWORD, needed over TCP) and the database
# POSTGRES_DB; then run the server as user postgres. Other commands run as given.
set -euo pipefail
if [[ "${1:-postgres}" != postgres && "${1:0:1}" != - ]]; then
  exec "$@"
fi
[[ "${1:-}" == postgres ]] && shift
user="${POSTGRES_USER:-postgres}"
db="${POSTGRES_DB:-$user}"
: "${POSTGRES_PASSWORD:?POSTGRES_PASSWORD must be set}"
chown postgres:postgres "$PGDATA"
chmod 700 "$PGDATA"
if [[ ! -s "$PGDATA/PG_VERSION" ]]; then
  pwfile=$(mktemp)
  printf '%s\n' "$POSTGRES_PASSWORD" >"$pwfile"
  chown postgres "$pwfile"
  gosu postgres initdb -U "$user" --pwfile="$pwfile" --encoding=UTF8 --locale=C.UTF-8 --auth-local=trust \
    --auth-host=scram-sha-256 >/dev/null
  rm -f "$pwfile"
  echo "listen_addresses = '*'" >>"$PGDATA/postgresql.conf"
  echo "host all all all scram-sha-256" >>"$PGDATA/pg_hba.conf"
  if [[ "$db" != postgres ]]; then
    gosu postgres pg_ctl -w -o "-c listen_addresses=" start >/dev/null
    gosu postgres psql -q -U "$user" -d postgres -c "CREATE DATABASE \"$db\""
    gosu postgres pg_ctl -w -m fast stop >/dev/null
  fi
  echo "created database $db for user $user"
fi
exec gosu postgres postgres "$@"
