#!/usr/bin/env bash
# Trains methods on one env for the given seeds (the paper's budget: 2M env steps unless STEPS is
# set), then writes docs/results-TAG.md from the run summaries. Two runs go in parallel, one thread
# each (2 cores). Runs that already have a summary.json are kept (delete runs/cmp-TAG-* to start over).
# The demonstrations are built once into runs/demos-TAG.npz (MuJoCo envs need their experts in
# experts/ENV, see scripts/train_experts.sh).
# Usage: [ALGOS="gail infogail ..."] [STEPS=N] [TAG=name] scripts/compare.sh ENV [SEEDS...]
set -euo pipefail
cd "$(dirname "$0")/.."
env=${1:?usage: scripts/compare.sh ENV [SEEDS...]}
shift
seeds=("${@:-0}")
tag=${TAG:-$env}
cargo build --release -q
bin=target/release/imitate
mkdir -p runs
[ -f "runs/demos-$tag.npz" ] || $bin demos --env "$env" --out "runs/demos-$tag.npz"
read -r -a algos <<< "${ALGOS:-bc bc-unconditional gail infogail intention-gan elastic-infogail cgail acgail triple-gail ess-infogail-no-gs ess-infogail-no-rim ess-infogail}"
steps=()
[ -z "${STEPS:-}" ] || steps=(--env-steps "$STEPS")
jobs=()
for s in "${seeds[@]}"; do for a in "${algos[@]}"; do
  [ -f "runs/cmp-$tag-$a-s$s/summary.json" ] || jobs+=("$a $s")
done; done
[ ${#jobs[@]} -eq 0 ] || printf '%s\n' "${jobs[@]}" | xargs -P 2 -L 1 bash -c \
  "$bin train -q --no-progress --set threads=1 ${steps[*]:-} --env $env --algo \$0 --seed \$1 --demos runs/demos-$tag.npz --out runs/cmp-$tag-\$0-s\$1 --force"
$bin report --out "docs/results-$tag.md" runs/cmp-"$tag"-*
