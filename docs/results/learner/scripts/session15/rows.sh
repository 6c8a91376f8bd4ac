#!/bin/bash
# Session 15: session 12's 2,400-episode row (seed 0, one keypoint_state head) with goals from the prior with the
# destination pointer (prior_move_pointer; trained by train_pointer_prior.sh on the demo's VQ-VAE and data), with
# the measured table's waypoint targets (goal) and with goal_pick; both at once, from the pinned snapshot
# /work/s15/code15b.
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 SEED=${SEED:-0}
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s15/logs; PRIOR=/work/s12/priors/pointer_policy
bash $ROW ours_ptr ours:$PRIOR > $LOG/ours_ptr.log 2>&1 &
TARGETS=goal_pick bash $ROW ours_ptr_pick ours:$PRIOR > $LOG/ours_ptr_pick.log 2>&1 &
wait
