#!/usr/bin/env bash
# Every method on the 2D trajectory task (2M env steps, imbalance 20, 1% labels) for the given
# seeds -> docs/results-2d.md. Usage: scripts/compare_2d.sh [SEEDS...]   (default: 0)
# See scripts/compare.sh for the details (parallel jobs, kept runs, ALGOS).
set -euo pipefail
cd "$(dirname "$0")/.."
TAG=2d exec scripts/compare.sh trajectory2d "$@"
