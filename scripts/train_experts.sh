#!/usr/bin/env bash
# Trains the per-mode experts of the MuJoCo tasks into experts/ENV/mode-K.* (skips modes that
# already have one) and prints each expert's record. Usage: scripts/train_experts.sh [ENV...]
# (default: reacher6 walker2d pusher6 humanoid). `reacher6-kK` is Reacher with K targets
# (Table 3), into experts/reacher6-kK. Env steps per mode: reacher6 300k, walker2d 1M,
# pusher6 3M (with the demonstrations' action noise), humanoid 3M; override with STEPS=N.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q -p imitate-cli
bin=target/release/imitate
envs=("$@")
[ ${#envs[@]} -eq 0 ] && envs=(reacher6 walker2d pusher6 humanoid)
for name in "${envs[@]}"; do
  env=$name
  case $name in
    reacher6) modes=6; steps=300000; extra=() ;;
    reacher6-k[0-9]*)
      env=reacher6; modes=${name#reacher6-k}; steps=300000
      extra=(--env-param "num_modes=$modes") ;;
    pusher6) modes=6; steps=3000000; extra=(--set action_noise=0.1) ;;
    walker2d) modes=3; steps=1000000; extra=() ;;
    humanoid) modes=3; steps=3000000; extra=(--set reward_scale=0.1 --set normalize_obs=true) ;;
    *) echo "unknown env $name" >&2; exit 2 ;;
  esac
  steps=${STEPS:-$steps}
  for ((k = 0; k < modes; k++)); do
    if [ -f "experts/$name/mode-$k.json" ]; then
      echo "experts/$name/mode-$k.json exists, skipped"
      continue
    fi
    "$bin" --no-progress expert --env "$env" --mode "$k" --env-steps "$steps" "${extra[@]}" \
      --out "experts/$name"
  done
done
