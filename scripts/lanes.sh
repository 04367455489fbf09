#!/usr/bin/env bash
# The training lanes of a 2-core machine: each lane is one core that trains its study
# files in turn, one run at a time (guidedrl study FILE --workers 1). A study that has
# finished is skipped in seconds, so each lane lists every study it ever had to train and
# `start` is always the same command: the lanes pick up where the last stop left them
# (the studies resume their runs from their checkpoints).
#
#   bash scripts/lanes.sh start    # both lanes, in the background (nice 10)
#   bash scripts/lanes.sh status   # what each lane trains now; its runs' last rows, time to go
#   bash scripts/lanes.sh stop     # graceful: each run stops at its next episode end
#                                  # with a checkpoint; waits until they have
#   bash scripts/lanes.sh stop b   # one lane only (the other core for a CI run, say);
#                                  # `start` then starts just the stopped one
#
# Logs: training/lane-<name>.log. State (pids, stop marks): training/lanes/.
# A running lane's bash reads this file as it goes: change it while the lanes are stopped,
# or replace it whole (git checkout, sed -i, an editor that writes a new file) — never
# rewrite it in place (`> lanes.sh`, Python's open(path, 'w')): a lane returning from its
# loop would go on reading the new text at the old offset.
set -euo pipefail
SELF=$(realpath "$0")
cd "$(dirname "$SELF")/.."

# Lane a: issue 41's 1M-step runs. Lane b: issue 44 (its driving baselines, the refresh
# of results/pomdp's non-privileged rows — the minutes-long rows on every task first,
# then recurrent SAC's hour-long ones —, the result sets, the normalisation rows). When
# lane a's runs are done it joins lane b on lane b's last studies: two drivers over one
# study train each run once (each claims a run before it starts it and skips the runs
# the other has claimed: guidedrl.experiments.claims).
LANE_a=(
  "studies/pomdp-1m.toml"
  "studies/privileged-targets-result-mujoco.toml"
  "studies/privileged-targets-result.toml"
  "studies/pomdp-normalisation.toml"
  "studies/pomdp.toml"
)
LANE_b=(
  "studies/privileged-targets.toml"
  "studies/driving-v2.toml --algorithms sac --observability partial"
  "studies/pomdp.toml --observability partial --algorithms sac,sac-h4,td3"
  "studies/pomdp.toml --observability partial --algorithms sac,sac-h4,td3,recurrent-sac"
  "studies/privileged-targets-result-mujoco.toml"
  "studies/privileged-targets-result.toml"
  "studies/pomdp-normalisation.toml"
  "studies/pomdp.toml"
)
LANES=(a b)
STATE=${LANES_STATE:-training/lanes}  # (the variables: for tests/test_lanes.py)
LOGS=${LANES_LOGS:-training}
RUNS=${LANES_RUNS:-training results}  # where status looks for the runs being trained
GUIDEDRL=${GUIDEDRL:-$PWD/.venv/bin/guidedrl}

# Whether the pid in file $1 is alive and is what it should be ($2 in its command line):
# a pid file a recovered work tree kept may name another machine's process.
alive() {
  [[ -f $1 ]] || return 1
  local pid
  pid=$(cat "$1")
  kill -0 "$pid" 2>/dev/null && tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null | grep -q -- "$2"
}

run_lane() {  # the lane's studies in turn, until a stop mark
  local lane=$1 entry child
  local -n studies="LANE_$lane"
  for entry in "${studies[@]}"; do
    [[ -e $STATE/$lane.stop ]] && break
    echo "== $(date -u +%FT%TZ) lane $lane: guidedrl study $entry --workers 1"
    # shellcheck disable=SC2086  # entry is a file and its flags
    "$GUIDEDRL" study $entry --workers 1 &
    child=$!
    echo "$child" >"$STATE/$lane.driver"
    # a stop that came between the check above and the driver file: stop this one too
    [[ -e $STATE/$lane.stop ]] && kill -TERM "$child"
    wait "$child" || echo "== lane $lane: guidedrl study $entry exited $?"
  done
  rm -f "$STATE/$lane.driver" "$STATE/$lane.pid"
  echo "== $(date -u +%FT%TZ) lane $lane: ended"
}

start() {
  mkdir -p "$STATE"
  for lane in "${LANES[@]}"; do
    if alive "$STATE/$lane.pid" lanes.sh; then
      echo "lane $lane: already running (pid $(cat "$STATE/$lane.pid"))"
      continue
    fi
    if alive "$STATE/$lane.driver" guidedrl; then
      echo "lane $lane: its lane is gone but its study runs (pid $(cat "$STATE/$lane.driver"))" \
        "- stop it first: kill -TERM $(cat "$STATE/$lane.driver")" >&2
      continue
    fi
    rm -f "$STATE/$lane.stop" "$STATE/$lane.driver"
    # its own session: a signal to the caller's process group does not reach the lanes
    nohup setsid nice -n 10 bash "$SELF" run "$lane" >>"$LOGS/lane-$lane.log" 2>&1 &
    echo $! >"$STATE/$lane.pid"
    echo "lane $lane: started (pid $!, log $LOGS/lane-$lane.log)"
  done
}

stop() {
  local stopping=() lanes=("${@:-${LANES[@]}}")
  for lane in "${lanes[@]}"; do
    if [[ ! " ${LANES[*]} " == *" $lane "* ]]; then
      echo "lanes.sh: no lane '$lane' (the lanes: ${LANES[*]})" >&2
      exit 2
    fi
  done
  for lane in "${lanes[@]}"; do
    if ! alive "$STATE/$lane.pid" lanes.sh; then
      echo "lane $lane: not running"
      continue
    fi
    stopping+=("$lane")
    [[ -e $STATE/$lane.stop ]] && continue  # asked already: a second SIGTERM kills runs
    touch "$STATE/$lane.stop"               # no next study
    if alive "$STATE/$lane.driver" guidedrl; then  # the study stops its run, checkpointed
      kill -TERM "$(cat "$STATE/$lane.driver")"
    fi
  done
  for lane in "${stopping[@]}"; do
    while alive "$STATE/$lane.pid" lanes.sh; do sleep 5; done
    rm -f "$STATE/$lane.stop"
    echo "lane $lane: stopped"
  done
}

# "step S, eval return R, ~M min to go at V steps/s" from a run's last progress row (its
# columns found by name) and its config's step budget; "at most" where the run ends by an
# episode count first (driving), "no evaluation yet" where only the header is written
progress_line() {
  local budget bound=""
  budget=$(grep -o '"steps": [0-9]*' "$1/config.json" 2>/dev/null | grep -o '[0-9]*$')
  grep -q '"episodes": [0-9]' "$1/config.json" 2>/dev/null && bound="at most "
  awk -F, -v budget="${budget:-0}" -v bound="$bound" '
    NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
    { step = $col["step"]; ret = $col["eval_return_mean"]; rate = $col["steps_per_second"] }
    END {
      if (NR < 2) { print "no evaluation yet"; exit }
      line = sprintf("step %d, eval return %.1f", step, ret)
      if (rate > 0 && budget > step)
        line = line sprintf(", %s~%.0f min to go at %.0f steps/s", bound, (budget - step) / rate / 60, rate)
      print line
    }' "$1/progress.csv"
}

status() {
  for lane in "${LANES[@]}"; do
    if alive "$STATE/$lane.pid" lanes.sh; then
      echo "lane $lane: running; $(grep '^== ' "$LOGS/lane-$lane.log" | tail -n 1)"
    else
      echo "lane $lane: not running"
    fi
  done
  # the runs being trained: the locks someone holds, and each run's last progress row
  # shellcheck disable=SC2086  # RUNS: the folders to search, split on spaces
  find $RUNS -name '.seed*.lock' 2>/dev/null | while read -r lock; do
    # "pid N on HOST", written by its holder: a lock file a killed process left is skipped
    holder=$(awk '{print $2}' "$lock" 2>/dev/null)
    [[ -n $holder ]] && kill -0 "$holder" 2>/dev/null || continue
    run=$(dirname "$lock")/$(basename "$lock" .lock | cut -c2-)
    [[ -f $run/progress.csv ]] || continue
    echo "  $run: $(progress_line "$run")"
  done
}

case ${1:-} in
  start) start ;;
  stop) shift; stop "$@" ;;
  status) status ;;
  run) run_lane "$2" ;;
  *) echo "usage: bash scripts/lanes.sh start|stop [LANE...]|status" >&2; exit 2 ;;
esac
exit
