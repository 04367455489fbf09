#!/usr/bin/env bash
# Issue 26's result set, the parts that do not depend on which arm the pilot chooses
# (results/driving/v2/pilot/RULE.md): guided SAC without imitation on the driving task
# PO-v2, seeds 1-3, and, so that every MuJoCo comparison is 5 seeds against 5, seeds 3-4
# of the published guided SAC and of each task's best baseline on Hopper (SAC, and
# asymmetric SAC, the best final-return IQM), InvertedDoublePendulum (SAC at H = 4) and
# Swimmer (SAC) at 100,000 steps (HalfCheetah and Walker2d have 5 seeds already).
# Finished runs are skipped and interrupted ones resumed: rerun it to pick up.
#   bash scripts/imitation_result_set.sh [WORKERS]   (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
workers=${1:-1}
status=0
guidedrl study studies/thesis.toml --budget 100000 --seeds 5 --out results/pomdp \
  --observability partial --tasks Hopper,InvertedDoublePendulum,Swimmer \
  --algorithms guided-sac,sac --workers "$workers" || status=1
guidedrl study studies/ablations.toml --budget 100000 --seeds 5 --out results/pomdp \
  --algorithms asym-sac --tasks Hopper --workers "$workers" || status=1
guidedrl study studies/ablations.toml --budget 100000 --seeds 5 --out results/pomdp \
  --algorithms sac-h4 --tasks InvertedDoublePendulum --workers "$workers" || status=1
guidedrl report results/pomdp --out results/pomdp/report || status=1
guidedrl study studies/imitation-gap.toml --workers "$workers" || status=1
exit $status
