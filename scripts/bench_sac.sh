#!/usr/bin/env bash
# SAC speed side by side: imitate's `expert --algo sac` on reacher6 against
# Stable-Baselines3's SAC on gymnasium's Reacher-v5, same networks (256x256),
# batch 256, one gradient step per env step, THREADS threads each (default 1:
# ours `sac.threads`, theirs `torch.set_num_threads`), one after the other on
# this machine. Prints the CPU, both rates and the ratio. MATMUL=bf16 runs our
# products on AMX tiles (`sac.matmul`; SB3 stays f32).
#   PY=/path/to/python-with-sb3 [THREADS=2] [MATMUL=bf16] scripts/bench_sac.sh [STEPS] [RANDOM_STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-4000}
starts=${2:-1000}
py=${PY:-python3}
threads=${THREADS:-1}
matmul=${MATMUL:-f32}
grep -m1 "model name" /proc/cpuinfo || true
cargo build --release -q -p imitate-cli
out=$(mktemp -d)
t0=$(date +%s.%N)
target/release/imitate expert --env reacher6 --mode 0 --algo sac --env-steps "$starts" \
    --set sac.start_steps="$starts" --set sac.learning_starts="$starts" --set sac.threads="$threads" --set sac.matmul="$matmul" --out "$out/warm" -q
t1=$(date +%s.%N)
target/release/imitate expert --env reacher6 --mode 0 --algo sac --env-steps "$steps" \
    --set sac.start_steps="$starts" --set sac.learning_starts="$starts" --set sac.threads="$threads" --set sac.matmul="$matmul" --out "$out/run" -q
t2=$(date +%s.%N)
# Our learning phase: the whole run minus a run of only the random phase.
ours=$(python3 -c "print(($steps - $starts) / (($t2 - $t1) - ($t1 - $t0)))")
echo "imitate $((steps - starts)) learning steps, $threads thread(s), $matmul products: $ours steps/s"
theirs=$("$py" scripts/bench_sac_sb3.py "$steps" "$starts" "$threads" | tee /dev/stderr | sed 's/.*: \([0-9.]*\) steps\/s/\1/')
python3 -c "print(f'imitate / SB3 = {$ours / $theirs:.2f}x')"
rm -rf "$out"
