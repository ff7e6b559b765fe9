#!/usr/bin/env bash
# Set up Gen2Real on a fresh Debian machine: system packages, a virtual
# environment in .venv, and the project installed (editable) with its dev extras.
# Safe to run again: present packages are skipped, pip installs only what changed.
set -euo pipefail
cd "$(dirname "$0")/.."

pkgs=(libusb-1.0-0 libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri)
# the slow tier's browser and database tests (pytest -m slow): GEN2REAL_SLOW_DEPS=1 bash scripts/setup.sh
if [ "${GEN2REAL_SLOW_DEPS:-0}" = 1 ]; then pkgs+=(chromium postgresql); fi
need_pkgs=()
for pkg in "${pkgs[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        need_pkgs+=("$pkg")
    fi
done
if ((${#need_pkgs[@]})); then
    echo "[setup] installing system packages: ${need_pkgs[*]}"
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_pkgs[@]}"
fi

PY="${PYTHON:-python3.11}"
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
    echo "[setup] creating .venv with $PY"
    "$PY" -m venv .venv
fi
stamp=.venv/.gen2real-install-stamp
want="$(sha256sum pyproject.toml | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    echo "[setup] installing the project into .venv (first time: a few minutes)"
    # (pip warns about this machine's extra package indexes on every line: keep the log readable)
    .venv/bin/pip install -q -e ".[dev]" 2>&1 | grep -v "^WARNING: Location" || true
    .venv/bin/python -c "import gen2real, prefect, mujoco, open3d, torch" \
        || { echo "[setup] the install is broken"; exit 1; }
    echo "$want" > "$stamp"
else
    echo "[setup] .venv is up to date"
fi
