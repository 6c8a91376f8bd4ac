#!/bin/bash
# Session 25: `affordhub eval --workers 1` before (LIB_BEFORE: torch's default threads in the main process) and after
# (LIB_AFTER: one math thread, as a worker) the change, alone and two side by side, on one explored policy;
# prints each run's wall time and successes. Usage: eval_threads.sh POLICY OUT LIB_BEFORE LIB_AFTER [EPISODES]
set -u
POLICY=$1 OUT=$2 BEFORE=$3 AFTER=$4 EPISODES=${5:-10}
AFFORDHUB=${AFFORDHUB:-affordhub}
mkdir -p "$OUT"
one() {  # LIB SEED DIR: one evaluation, its wall time and success count
  local start=$(date +%s.%N)
  PYTHONPATH=$1 $AFFORDHUB eval --policy "$POLICY" --episodes "$EPISODES" --seed "$2" --videos 0 --workers 1 \
    --no-progress --out "$3" > "$3.log" 2>&1
  local rc=$?
  printf '%s seed %s rc %s wall %.1f s successes %s\n' "$(basename "$3")" "$2" "$rc" \
    "$(echo "$(date +%s.%N) - $start" | bc)" \
    "$(python3 -c "import json,sys; i=json.load(open(sys.argv[1])); print(sum(e['success'] for e in i['per_episode']))" "$3/eval_info.json")"
}
for LABEL in before after; do
  LIB=$BEFORE; [ $LABEL = after ] && LIB=$AFTER
  echo "load $(cut -d' ' -f1-3 /proc/loadavg)"
  one "$LIB" 0 "$OUT/${LABEL}_alone"
  one "$LIB" 0 "$OUT/${LABEL}_pair_a" & one "$LIB" 1 "$OUT/${LABEL}_pair_b" & wait
done
