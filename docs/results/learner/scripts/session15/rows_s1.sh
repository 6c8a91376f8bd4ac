#!/bin/bash
# Session 15: seed 1 of the goal_pick row with the destination-pointer prior, and its control with the demo's prior
# (session 13 ran that control at seed 0 only); both at once, session 12's row.sh, from the pinned snapshot.
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 SEED=1 TARGETS=goal_pick
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s15/logs
bash $ROW ours_ptr_pick_s1 ours:/work/s12/priors/pointer_policy > $LOG/ours_ptr_pick_s1.log 2>&1 &
bash $ROW ours_pick_s1 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_pick_s1.log 2>&1 &
wait
