#!/usr/bin/env bash
# Issue 41's runs (studies/pomdp-1m.toml): 1,000,000 steps, seed by seed so that a
# complete, comparable slice exists early (seed 0 of every row on both tasks, then seed 1,
# then seed 2). The study writes to RUNS (default ~/guidedrl-runs/pomdp-1m, outside the
# work tree, so that a fresh checkout still resumes the unfinished runs' checkpoints);
# every finished run is copied, without its checkpoints, to results/pomdp-1m.
#   bash scripts/pomdp_1m.sh [WORKERS]        (default 1: one core)
set -euo pipefail
cd "$(dirname "$0")/.."
workers=${1:-1}
runs=${RUNS:-$HOME/guidedrl-runs/pomdp-1m}
status=0
sync_results() {
  mkdir -p results/pomdp-1m
  (cd "$runs" && find . -name policy.safetensors -printf '%h\n') | while read -r d; do
    mkdir -p "results/pomdp-1m/$d"
    (cd "$runs/$d" && tar cf - --exclude=checkpoints --exclude=agent.safetensors \
      --exclude='.*.lock' .) | (cd "results/pomdp-1m/$d" && tar xf -)
  done
  cp "$runs"/pomdp-1m.toml "$runs"/status.json "$runs"/commands.txt results/pomdp-1m/ 2>/dev/null || true
}
for n in 1 2 3; do
  guidedrl study studies/pomdp-1m.toml --out "$runs" --seeds "$n" --tasks HalfCheetah \
    --workers "$workers" || status=1
  sync_results
  guidedrl study studies/pomdp-1m.toml --out "$runs" --seeds "$n" --tasks Walker2d \
    --algorithms sac,td3,guided-sac --workers "$workers" || status=1
  sync_results
done
exit $status
