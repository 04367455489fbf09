#!/usr/bin/env bash
# The training lanes of a 2-core machine: each lane is one core that trains its study
# files in turn, one run at a time (guidedrl study FILE --workers 1). A study that has
# finished is skipped in seconds, so each lane lists every study it ever had to train and
# `start` is always the same command: the lanes pick up where the last stop left them
# (the studies resume their runs from their checkpoints).
#
#   bash scripts/lanes.sh start    # both lanes, in the background (nice 10)
#   bash scripts/lanes.sh status   # what each lane trains now, and its runs' last rows
#   bash scripts/lanes.sh stop     # graceful: each run stops at its next episode end
#                                  # with a checkpoint; waits until they have
#
# Logs: training/lane-<name>.log. State (pids, stop marks): training/lanes/.
# A running lane's bash reads this file as it goes: change it while the lanes are stopped,
# or replace it whole (git checkout, sed -i, an editor that writes a new file).
set -euo pipefail
cd "$(dirname "$0")/.."

# Lane a: issue 41's 1M-step runs. Lane b: issue 44 (its driving baselines, the refresh
# of results/pomdp's non-privileged rows, the result sets, the normalisation rows).
LANE_a=(
  "studies/pomdp-1m.toml"
)
LANE_b=(
  "studies/privileged-targets.toml"
  "studies/driving-v2.toml --algorithms sac --observability partial"
  "studies/pomdp.toml --observability partial --algorithms sac,sac-h4,td3,recurrent-sac"
  "studies/privileged-targets-result-mujoco.toml"
  "studies/privileged-targets-result.toml"
  "studies/pomdp-normalisation.toml"
  "studies/pomdp.toml"
)
LANES=(a b)
STATE=training/lanes
GUIDEDRL=${GUIDEDRL:-$PWD/.venv/bin/guidedrl}

alive() { [[ -f $1 ]] && kill -0 "$(cat "$1")" 2>/dev/null; }

run_lane() {  # the lane's studies in turn, until a stop mark
  local lane=$1 entry
  local -n studies="LANE_$lane"
  for entry in "${studies[@]}"; do
    [[ -e $STATE/$lane.stop ]] && break
    echo "== $(date -u +%FT%TZ) lane $lane: guidedrl study $entry --workers 1"
    # shellcheck disable=SC2086  # entry is a file and its flags
    "$GUIDEDRL" study $entry --workers 1 &
    echo $! >"$STATE/$lane.driver"
    wait $! || echo "== lane $lane: guidedrl study $entry exited $?"
  done
  rm -f "$STATE/$lane.driver" "$STATE/$lane.pid"
  echo "== $(date -u +%FT%TZ) lane $lane: ended"
}

start() {
  mkdir -p "$STATE"
  for lane in "${LANES[@]}"; do
    if alive "$STATE/$lane.pid"; then
      echo "lane $lane: already running (pid $(cat "$STATE/$lane.pid"))"
      continue
    fi
    rm -f "$STATE/$lane.stop"
    nohup nice -n 10 bash "$0" run "$lane" >>"training/lane-$lane.log" 2>&1 &
    echo $! >"$STATE/$lane.pid"
    echo "lane $lane: started (pid $!, log training/lane-$lane.log)"
  done
}

stop() {
  for lane in "${LANES[@]}"; do
    alive "$STATE/$lane.pid" || { echo "lane $lane: not running"; continue; }
    touch "$STATE/$lane.stop"  # no next study
    if alive "$STATE/$lane.driver"; then  # the study stops its run with a checkpoint
      kill -TERM "$(cat "$STATE/$lane.driver")"
    fi
  done
  for lane in "${LANES[@]}"; do
    while alive "$STATE/$lane.pid"; do sleep 5; done
    rm -f "$STATE/$lane.stop"
    echo "lane $lane: stopped"
  done
}

status() {
  for lane in "${LANES[@]}"; do
    if alive "$STATE/$lane.pid"; then
      echo "lane $lane: running; $(grep '^== ' "training/lane-$lane.log" | tail -n 1)"
    else
      echo "lane $lane: not running"
    fi
  done
  # the runs being trained: their lock files, and each one's last progress row
  find training results -name '.seed*.lock' 2>/dev/null | while read -r lock; do
    run=$(dirname "$lock")/$(basename "$lock" .lock | cut -c2-)
    [[ -f $run/progress.csv ]] || continue
    echo "  $run: step $(tail -n 1 "$run/progress.csv" | cut -d, -f1)," \
      "eval return $(tail -n 1 "$run/progress.csv" | cut -d, -f3)"
  done
}

case ${1:-} in
  start) start ;;
  stop) stop ;;
  status) status ;;
  run) run_lane "$2" ;;
  *) echo "usage: bash scripts/lanes.sh start|stop|status" >&2; exit 2 ;;
esac
