#!/usr/bin/env bash
# Trains every method on the 2D trajectory task with the paper's budget
# (2M env steps, imbalance 20, 1% labels) for the given seeds, then writes
# docs/results-2d.md from the run summaries. Two runs go in parallel, one thread each (2 cores).
# Runs that already have a summary.json are kept (delete runs/cmp-2d-* to start over).
# Usage: scripts/compare_2d.sh [SEEDS...]   (default: 0)
set -euo pipefail
cd "$(dirname "$0")/.."
seeds=("${@:-0}")
cargo build --release -q
bin=target/release/imitate
mkdir -p runs
[ -f runs/demos-2d.npz ] || $bin demos --env trajectory2d --out runs/demos-2d.npz
algos=(bc bc-unconditional gail infogail intention-gan elastic-infogail cgail acgail triple-gail ess-infogail-no-gs ess-infogail-no-rim ess-infogail)
jobs=()
for s in "${seeds[@]}"; do for a in "${algos[@]}"; do
  [ -f "runs/cmp-2d-$a-s$s/summary.json" ] || jobs+=("$a $s")
done; done
[ ${#jobs[@]} -eq 0 ] || printf '%s\n' "${jobs[@]}" | xargs -P 2 -L 1 bash -c \
  "$bin train -q --no-progress --set threads=1 --algo \$0 --seed \$1 --demos runs/demos-2d.npz --out runs/cmp-2d-\$0-s\$1 --force"
$bin report --out docs/results-2d.md runs/cmp-2d-*
