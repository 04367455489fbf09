#!/usr/bin/env bash
# The main job on a small default: set up, train SAC with a 4-step history on the
# partially observable InvertedDoublePendulum, evaluate the saved policy, plot the curve.
#   bash scripts/quickstart.sh                 # fresh machine: creates .venv first
#   SKIP_INSTALL=1 STEPS=2000 bash scripts/quickstart.sh   # reuse the current Python
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-30000}
OUT=${OUT:-runs/quickstart}
EVAL_EVERY=${EVAL_EVERY:-$(( STEPS / 6 > 0 ? STEPS / 6 : 1 ))}
if [ "${SKIP_INSTALL:-0}" != 1 ]; then
  python3 -m venv .venv
  . .venv/bin/activate
  pip install -q --upgrade pip
  pip install -q -e . -c constraints.txt  # the versions the results were recorded with
fi
PY=${PYTHON:-python}
"$PY" -m guidedrl train --algo sac --env guidedrl/POMDP-InvertedDoublePendulum-v4 \
  --history 4 --steps "$STEPS" --start-steps $(( STEPS / 6 )) --update-after 1000 \
  --eval-every "$EVAL_EVERY" --eval-episodes 10 --seed 0 --out "$OUT" --overwrite
"$PY" -m guidedrl eval "$OUT" --episodes 10
"$PY" -m guidedrl plot "$OUT" --out "$OUT/curve.png"
