#!/usr/bin/env bash
# Installs the external methods of the leaderboard on a fresh Debian machine (as root):
# COLMAP 3.8 from Debian (CPU), and pycolmap (COLMAP 4.x) and openmvg-rs from PyPI, each in its
# own virtual environment (.venv-pycolmap, .venv-openmvg; pinned in
# bench/adapters/requirements-*.txt), which `bench` finds by itself. Safe to re-run: what is
# there already is left alone. `bench` runs without them and says which rows it skipped.
set -euo pipefail
cd "$(dirname "$0")/.."

missing=()
command -v colmap >/dev/null || missing+=(colmap)
command -v python3 >/dev/null || missing+=(python3 python3-venv)
if [ ${#missing[@]} -gt 0 ]; then
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y "${missing[@]}"
fi

# venv NAME MODULE: the virtual environment .venv-NAME with bench/adapters/requirements-NAME.txt,
# unless it already imports MODULE.
venv() {
    local dir=".venv-$1"
    if "$dir/bin/python" -c "import $2" 2>/dev/null; then
        return
    fi
    rm -rf "$dir"
    if ! python3 -m venv "$dir" 2>/dev/null; then
        # Debian's python3 keeps venv in its own package.
        apt-get update
        DEBIAN_FRONTEND=noninteractive apt-get install -y python3-venv
        python3 -m venv "$dir"
    fi
    "$dir/bin/pip" install --quiet --disable-pip-version-check -r "bench/adapters/requirements-$1.txt"
}
venv pycolmap pycolmap
venv openmvg openmvg_rs

version() { ".venv-$1/bin/python" -c "import $2; print($2.__version__)"; }
echo "setup: $(colmap -h 2>/dev/null | grep -m1 -o 'COLMAP [0-9.]*'), pycolmap $(version pycolmap pycolmap), openmvg-rs $(version openmvg openmvg_rs)"
