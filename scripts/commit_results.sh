#!/usr/bin/env bash
# Stages the finished cells of a sweep directory (those with summary.json):
# their config.toml, env_spec.json, metrics.csv and summary.json, plus the
# sweep's spec.toml and sweep.json. Cells still training are left out, so a
# later run of the sweep, anywhere, finds them unfinished and trains them.
#   scripts/commit_results.sh experiments/results/table1 && git commit -m ...
set -euo pipefail
dir=${1:?usage: scripts/commit_results.sh SWEEP_DIR}
git add "$dir/spec.toml" "$dir/sweep.json"
find "$dir" -name summary.json | while read -r s; do
    cell=$(dirname "$s")
    for f in config.toml env_spec.json metrics.csv summary.json; do
        [ -f "$cell/$f" ] && git add "$cell/$f"
    done
done
git status --short "$dir" | grep -c '^A' || true
