#!/usr/bin/env bash
# Issue 26's result set (results/driving/v2/pilot/RULE.md, "The chosen arm"), in two lanes
# that can run side by side, one core each:
#
#   driving: the chosen arm (guided-tgrl) on the driving task PO-v2 and v2, seeds 1-3, and
#     guided SAC without imitation on PO-v2, seeds 1-3 (studies/imitation-gap.toml), the
#     chosen arm's runs first (PO-v2, then v2); then the driving report, with the pilot's
#     seed 0 of the chosen arm beside the study's rows;
#   mujoco: the chosen arm on the five partially observable MuJoCo tasks, 5 seeds at
#     100,000 steps, and, so that every comparison is 5 seeds against 5, seeds 3-4 of the
#     published guided SAC and of each task's best baseline on Hopper (SAC, and asymmetric
#     SAC, the best final-return IQM), InvertedDoublePendulum (SAC at H = 4) and Swimmer
#     (SAC) (HalfCheetah and Walker2d have 5 seeds already); then the MuJoCo report.
#
# Finished runs are skipped and interrupted ones resumed: rerun it to pick up. A driving
# run takes about 90 min on one core: with WORKERS 2 two of them train side by side.
#   bash scripts/imitation_result_set.sh [driving|mujoco|all] [WORKERS]   (default all 1)
set -euo pipefail
cd "$(dirname "$0")/.."
lane=${1:-all}
workers=${2:-1}
status=0

driving() {
  guidedrl study studies/imitation-gap.toml --algorithms guided-tgrl --workers "$workers" \
    || status=1
  guidedrl study studies/imitation-gap.toml --workers "$workers" || status=1
  guidedrl report --driving results/driving/v2/study results/driving/v2/pilot/runs/tgrl/seed0 \
    --out results/driving/v2 || status=1
}

mujoco() {
  guidedrl study studies/ablations.toml --budget 100000 --seeds 5 --out results/pomdp \
    --algorithms guided-tgrl --workers "$workers" || status=1
  guidedrl study studies/thesis.toml --budget 100000 --seeds 5 --out results/pomdp \
    --observability partial --tasks Hopper,InvertedDoublePendulum,Swimmer \
    --algorithms guided-sac,sac --workers "$workers" || status=1
  guidedrl study studies/ablations.toml --budget 100000 --seeds 5 --out results/pomdp \
    --algorithms asym-sac --tasks Hopper --workers "$workers" || status=1
  guidedrl study studies/ablations.toml --budget 100000 --seeds 5 --out results/pomdp \
    --algorithms sac-h4 --tasks InvertedDoublePendulum --workers "$workers" || status=1
  guidedrl report results/pomdp --out results/pomdp/report || status=1
}

case "$lane" in
  driving) driving ;;
  mujoco) mujoco ;;
  all) driving; mujoco ;;
  *) echo "imitation_result_set.sh: the lane must be driving, mujoco or all, got '$lane'" >&2; exit 2 ;;
esac
exit $status
