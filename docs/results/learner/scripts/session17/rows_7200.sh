#!/bin/bash
# Session 17: the measured table's recipe for ours (demo prior, `--waypoint-targets goal`, one keypoint_state head)
# with three times session 12's exploration at the same 2,400 updates: 7,200 episodes in 8 rounds of 900, 300
# updates each; seeds 0-2, the three at once, session 12's row.sh from a pinned snapshot of main at 6895fd3.
export CODE=${CODE:-/work/s17/code17} EPISODES=7200 PER_ROUND=900 UPDATES=300 TARGETS=goal
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s17/logs
for SEED in 0 1 2; do
  SEED=$SEED bash $ROW ours_7200_s$SEED ours:/work/s12/demo/runs/prior/policy > $LOG/ours_7200_s$SEED.log 2>&1 &
done
wait
