#!/bin/bash
# Session 16: session 15's goal_pick row (one keypoint_state head, 2,400 episodes) with goals from the pointer prior
# trained on 1,200 episodes (pointer_prior_1200.sh), seeds ${SEEDS:-0 1} at once; session 12's row.sh from a pinned
# snapshot of this session's code (CODE).
export CODE=${CODE:-/work/s16/code16} EPISODES=2400 PER_ROUND=300 UPDATES=300 TARGETS=goal_pick
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s16/logs; PRIOR=/work/s16/priors/pointer1200/policy
for SEED in ${SEEDS:-0 1}; do
  SEED=$SEED bash $ROW ours_ptr1200_pick_s$SEED ours:$PRIOR > $LOG/ours_ptr1200_pick_s$SEED.log 2>&1 &
done
wait
