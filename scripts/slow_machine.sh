#!/usr/bin/env bash
# The slow machine: the live tests (pytest -m ros: every real-node, suite and bag test) RUNS times in a
# row with everything on one core beside a busy loop on the same core.  Usage (make slow does it):
#   VENV=.venv RUNS=3 bash scripts/slow_machine.sh [pytest args]
# Each run's log: slow_machine_<n>.log in $LOGDIR (default: a new temporary directory).  Exit status: 0
# if every run passed.  DDS stays on loopback; each run has its own ROS_DOMAIN_ID.
set -u
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
RUNS=${RUNS:-3}
CORE=${CORE:-0}
LOGDIR=${LOGDIR:-$(mktemp -d /tmp/slow_machine_XXXXXX)}
mkdir -p "$LOGDIR"                     # (a LOGDIR given but not there made every run "exit 1 in 0 s")
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
taskset -c "$CORE" python3 -c 'while True: pass' &
BUSY=$!
trap 'kill $BUSY 2>/dev/null' EXIT
status=0
for i in $(seq 1 "$RUNS"); do
  export ROS_DOMAIN_ID=$(( (RANDOM % 90) + 10 ))
  start=$(date +%s)
  commit=$(git log --oneline -1 | cut -c1-7)
  taskset -c "$CORE" "$VENV/bin/python" -m pytest -q -p no:cacheprovider -m ros "${@:-test}" > "$LOGDIR/slow_machine_$i.log" 2>&1
  rc=$?
  [ $rc -eq 0 ] || status=1
  echo "run $i of $RUNS on core $CORE beside a busy loop ($commit): exit $rc in $(( $(date +%s) - start )) s: $(tail -1 "$LOGDIR/slow_machine_$i.log")"
done
echo "logs: $LOGDIR"
exit $status
