#!/usr/bin/env bash
# Issue 15's runs in results/pomdp/: guided SAC against baselines with the same
# temperature treatment, on the two tasks where it does not win (HalfCheetah and Walker2d,
# partially observable), 5 seeds. The existing rows (sac, guided-sac, sac-h4) gain seeds
# 3 and 4; the new rows run seeds 0-4:
#   - sac-tuned-alpha, sac-h4-tuned-alpha: SAC (H = 0, H = 4) with guided SAC's temperature
#   - guided-alpha-after-random-target-half and sac-tuned-alpha-after-random-target-half:
#     the temperature pilot's best schedule (results/pomdp/pilots/temperature), for both
#   - asym-sac (fixed α) and asym-sac-tuned-alpha (guided SAC's temperature: guided SAC
#     less its guide), guided-imitation-normalize, and guided-critic-state (the original's
#     critic, Q(s, a); issue 15 asked for it on HalfCheetah, where it was the best row, so
#     it also runs on Walker2d)
# Task by task, cheapest comparison first; finished runs are skipped and interrupted ones
# resumed, so rerunning this script picks up where it stopped.
#   bash scripts/fair_study.sh [BUDGET] [SEEDS] [OUT]   (defaults: 100000 5 results/pomdp)
set -euo pipefail
cd "$(dirname "$0")/.."
budget=${1:-100000}
seeds=${2:-5}
out=${3:-results/pomdp}
workers=${WORKERS:-2}
tasks=${TASKS:-HalfCheetah,Walker2d}
study() {
  guidedrl study "$@" --budget "$budget" --seeds "$seeds" --out "$out" --workers "$workers"
}
status=0
for task in ${tasks//,/ }; do
  study studies/thesis.toml --observability partial --algorithms sac,guided-sac \
    --tasks "$task" || status=1
  study studies/ablations.toml --tasks "$task" \
    --algorithms sac-tuned-alpha,guided-alpha-after-random-target-half,sac-tuned-alpha-after-random-target-half,asym-sac,guided-imitation-normalize \
    || status=1
  study studies/ablations.toml --tasks "$task" --algorithms sac-h4,sac-h4-tuned-alpha || status=1
  study studies/ablations.toml --tasks "$task" --algorithms asym-sac-tuned-alpha || status=1
  study studies/ablations.toml --tasks "$task" --algorithms guided-critic-state || status=1
  guidedrl report "$out" --out "$out/report"
done
exit $status
