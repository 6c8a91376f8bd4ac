#!/bin/bash
# Session 20 diagnostic: rows_clearance.sh's ensemble rows (pointer1200 goals, `--goal-clearance 0.07`, seeds 0-2,
# /work/s20/code20a) with each goal image replaced by the render of the move it shows (rendered_moves_explore.py),
# run as three jobs at once beside rows_clearance.sh's three.
set -e
HERE=$(cd "$(dirname "$0")" && pwd)
ROW=$HERE/../session12/row.sh
PRIOR=/work/s16/priors/pointer1200/policy
mkdir -p /work/s20/logs
for SEED in ${SEEDS:-0 1 2}; do
  CODE=/work/s20/code20a EPISODES=2400 PER_ROUND=300 SEED=$SEED EXTRA="--ensemble 3 --goal-clearance 0.07" \
    EXPLORE="python $HERE/rendered_moves_explore.py" \
    bash $ROW ours_ptr1200_c7_rendered_e3_s$SEED "ours:$PRIOR" > /work/s20/logs/ours_ptr1200_c7_rendered_e3_s$SEED.log 2>&1 &
done
wait
