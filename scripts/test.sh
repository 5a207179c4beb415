#!/usr/bin/env bash
# All tests on a fresh Debian machine (as root, with the Rust toolchain): installs what they
# need first (COLMAP and pycolmap through setup.sh; CloudCompare, whose C2M distances check
# ours; Chromium, which loads the results page), then `cargo test --workspace` with any
# arguments given. Safe to re-run: what is installed already is left alone.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if ! command -v CloudCompare >/dev/null || ! command -v chromium >/dev/null; then
    apt-get update
    DEBIAN_FRONTEND=noninteractive apt-get install -y cloudcompare chromium
fi
exec cargo test --workspace "$@"
