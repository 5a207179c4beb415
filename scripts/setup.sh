#!/usr/bin/env bash
# Installs the external methods of the leaderboard on a fresh Debian machine (as root):
# COLMAP 3.8 from Debian (CPU) and pycolmap (COLMAP 4.x, pinned in bench/adapters/requirements.txt)
# in the virtual environment .venv-pycolmap, which `bench` finds by itself. Safe to re-run: what
# is there already is left alone. `bench` runs without them and says which rows it skipped.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v colmap >/dev/null || missing+=(colmap)
command -v python3 >/dev/null || missing+=(python3 python3-venv)
if [ ${#missing[@]} -gt 0 ]; then
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
fi

venv=.venv-pycolmap
if ! "$venv/bin/python" -c "import pycolmap" 2>/dev/null; then
    rm -rf "$venv"
    if ! python3 -m venv "$venv" 2>/dev/null; then
        # Debian's python3 keeps venv in its own package.
        apt-get update
        DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv
        python3 -m venv "$venv"
    fi
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r bench/adapters/requirements.txt
fi
echo "setup: $(colmap -h 2>/dev/null | grep -m1 -o 'COLMAP [0-9.]*'), pycolmap $("$venv/bin/python" -c 'import pycolmap; print(pycolmap.__version__)')"
