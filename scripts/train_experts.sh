#!/usr/bin/env bash
# Trains the per-mode experts of the MuJoCo tasks into experts/ENV/mode-K.* (skips modes that
# already have one) and prints each expert's record. Usage: scripts/train_experts.sh [ENV...]
# (default: reacher6 walker2d pusher6 humanoid). Env steps per mode: reacher6 300k,
# walker2d 1M, pusher6 1M, humanoid 3M; override with STEPS=N.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p imitate-cli
bin=target/release/imitate
envs=("$@")
[ ${#envs[@]} -eq 0 ] && envs=(reacher6 walker2d pusher6 humanoid)
for env in "${envs[@]}"; do
  case $env in
    reacher6) modes=6; steps=300000; extra=() ;;
    pusher6) modes=6; steps=1000000; extra=() ;;
    walker2d) modes=3; steps=1000000; extra=() ;;
    humanoid) modes=3; steps=3000000; extra=(--set reward_scale=0.1 --set normalize_obs=true) ;;
    *) echo "unknown env $env" >&2; exit 2 ;;
  esac
  steps=${STEPS:-$steps}
  for ((k = 0; k < modes; k++)); do
    if [ -f "experts/$env/mode-$k.json" ]; then
      echo "experts/$env/mode-$k.json exists, skipped"
      continue
    fi
    "$bin" --no-progress expert --env "$env" --mode "$k" --env-steps "$steps" "${extra[@]}"
  done
done
