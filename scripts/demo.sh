#!/usr/bin/env bash
# Installs everything (scripts/install.sh) and runs the main job on demo data:
# simulates a 20 s sequence in a motion-capture-room-like hall with its prior map, inspects
# both, and serves them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
DEMO=data/demo
if [[ ! -f "$DEMO/metadata.json" ]]; then
  .venv/bin/paloc simulate --scene mcr --platform handheld --lidar vlp16 --seconds 20 --out "$DEMO"
fi
.venv/bin/paloc inspect "$DEMO"/*.bag
.venv/bin/paloc inspect "$DEMO/map.pcd"
# Finally the service: API, web UI and a worker on http://127.0.0.1:8000, with the demo
# sequence uploaded and processed (sign in as demo / demo-password).
exec .venv/bin/paloc serve --demo --demo-dir "$DEMO"
