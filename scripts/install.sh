#!/usr/bin/env bash
# Installs everything PALoc-GT needs on a fresh Debian machine: the system libraries the wheels
# link against (open3d needs libusb-1.0-0 and libgomp1), then a venv at .venv with the package.
# Idempotent: a second run only checks. Set PALOC_SKIP_APT=1 where apt is not available.
set -euo pipefail
cd "$(dirname "$0")/.."

# the package list is shared with docker/Dockerfile (which runs this script)
mapfile -t SYSTEM_PACKAGES < <(grep -v -e '^#' -e '^[[:space:]]*$' scripts/system-packages.txt)
if [[ "${PALOC_EXTRA_APT:-}" != "" ]]; then
  read -r -a extra <<<"$PALOC_EXTRA_APT"
  SYSTEM_PACKAGES+=("${extra[@]}")
fi

missing=()
for pkg in "${SYSTEM_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [[ ${#missing[@]} -gt 0 && "${PALOC_SKIP_APT:-0}" != "1" ]]; then
  echo "installing system packages: ${missing[*]}"
  SUDO=""; [[ $(id -u) -ne 0 ]] && SUDO="sudo"
  $SUDO apt-get update -q
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
if [[ ! -x .venv/bin/python ]]; then
  "$PYTHON" -m venv .venv
fi
.venv/bin/python -m pip install -q --upgrade pip
# PALOC_EXTRAS: the optional dependency groups: server (the service: API, queue, workers) and
# test; the image installs server only (no test tools)
EXTRAS="${PALOC_EXTRAS-server,test}"
# scripts/constraints.txt pins every dependency of paloc[server], so that the image and this
# machine have the same versions whenever each was installed
.venv/bin/python -m pip install -q -c scripts/constraints.txt -e ".${EXTRAS:+[$EXTRAS]}"
if [[ -d worker/paloc ]]; then
  echo "installed: $(.venv/bin/paloc version) in .venv"
else
  # docker/Dockerfile's first pass: the package metadata only, to install the dependencies
  echo "installed the dependencies in .venv (no sources yet)"
fi
