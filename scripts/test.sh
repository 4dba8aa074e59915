#!/usr/bin/env bash
# Installs everything (scripts/install.sh) and runs the whole test suite.
# Extra arguments go to pytest, e.g. `bash scripts/test.sh -m "not slow"`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
export MPLBACKEND=Agg
exec .venv/bin/python -m pytest "$@"
