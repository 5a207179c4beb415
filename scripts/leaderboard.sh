#!/usr/bin/env bash
# The full leaderboard on a fresh machine: installs COLMAP and pycolmap (scripts/setup.sh), then
# runs `bench run` with any arguments given (default: the standard suite into results/standard).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec cargo run -p bench -- run "$@"
