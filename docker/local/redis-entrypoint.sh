#!/bin/sh
# redis-server without protected mode (as the official image); other commands as given
set -eu
if [ "${1:-}" = redis-server ]; then
  shift
  exec redis-server --protected-mode no "$@"
fi
exec "$@"
