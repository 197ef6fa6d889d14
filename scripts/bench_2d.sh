#!/usr/bin/env bash
# Whole-run benchmark: the default job (Ess-InfoGAIL, 2D trajectory task, 2M env steps,
# evaluation every 200k steps included), timed end to end. Run it on an otherwise idle machine.
# Usage: scripts/bench_2d.sh [extra `imitate train` flags]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
out=runs/bench-2d
start=$(date +%s.%N)
target/release/imitate train --no-progress --out "$out" --force "$@"
end=$(date +%s.%N)
python3 - "$out/summary.json" "$start" "$end" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
wall = float(sys.argv[3]) - float(sys.argv[2])
print(f"process wall {wall:.1f}s (incl. demos + classifier); training loop {s['wall_s']:.1f}s for {s['env_steps']} env steps "
      f"= {s['env_steps_per_s']:.0f} env steps/s; rollout {s['rollout_s']:.1f}s, discriminator {s['disc_s']:.1f}s, "
      f"PPO {s['ppo_s']:.1f}s, evaluation {s['eval_s']:.1f}s")
PY
