#!/usr/bin/env bash
# The committed results/pomdp/ study (issue 5): studies/thesis.toml on the five partially
# observable tasks at a reduced budget (SAC, TD3, guided SAC), plus SAC with the same
# 4-step history as guided SAC (studies/ablations.toml's sac-h4), then the report.
# Task by task, so that a study cut short leaves whole tasks; finished runs are skipped
# and interrupted ones resumed, so rerunning this script picks up where it stopped.
#   bash scripts/pomdp_study.sh [BUDGET] [SEEDS] [OUT]   (defaults: 100000 3 results/pomdp)
set -euo pipefail
cd "$(dirname "$0")/.."
budget=${1:-100000}
seeds=${2:-3}
out=${3:-results/pomdp}
tasks=${TASKS:-Hopper,HalfCheetah,Walker2d,InvertedDoublePendulum,Swimmer}
status=0
for task in ${tasks//,/ }; do
  guidedrl study studies/thesis.toml --budget "$budget" --seeds "$seeds" --out "$out" \
    --observability partial --tasks "$task" || status=1
  guidedrl study studies/ablations.toml --budget "$budget" --seeds "$seeds" --out "$out" \
    --algorithms sac-h4 --tasks "$task" || status=1
  guidedrl report "$out" --out "$out/report"
done
exit $status
