#!/bin/bash
# Session 16: the destination-pointer prior with goal_pick (session 15's rows) with an ensemble of 3 heads, seeds
# 0-2, all three at once; session 12's row.sh from session 15's pinned snapshot (the code has not changed since).
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 TARGETS=goal_pick EXTRA="--ensemble 3"
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s16/logs; PRIOR=/work/s12/priors/pointer_policy
for SEED in 0 1 2; do
  SEED=$SEED bash $ROW ours_ptr_pick_e3_s$SEED ours:$PRIOR > $LOG/ours_ptr_pick_e3_s$SEED.log 2>&1 &
done
wait
