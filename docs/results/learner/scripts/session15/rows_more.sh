#!/bin/bash
# Session 15, after the fresh-clone checks: the seed-1 control of rows_s1.sh again from scratch (demo prior,
# goal_pick; the first try was stopped) and seed 2 of the destination-pointer prior with goal_pick; both at once.
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 TARGETS=goal_pick
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s15/logs
SEED=1 bash $ROW ours_pick_s1 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_pick_s1.log 2>&1 &
SEED=2 bash $ROW ours_ptr_pick_s2 ours:/work/s12/priors/pointer_policy > $LOG/ours_ptr_pick_s2.log 2>&1 &
wait
