#!/bin/bash
# Session 13: session 12's 2,400-episode rows of ours and oracle goals (seed 0) with --waypoint-targets goal_pick
# (a waypoint chunk whose goal image shows a stack becomes a pick-and-place onto the other object), both at once.
export CODE=${CODE:-/work/gq/code13} EPISODES=2400 PER_ROUND=300 TARGETS=goal_pick
ROW=$CODE/docs/results/learner/scripts/session12/row.sh; LOG=/work/s12/logs
( bash $ROW oracle_x3_pick oracle > $LOG/oracle_x3_pick.log 2>&1; echo "oracle_x3_pick rc $?" >> $LOG/goal_pick13.log ) &
( bash $ROW ours_x3_pick ours:/work/s12/demo/runs/prior/policy > $LOG/ours_x3_pick.log 2>&1; echo "ours_x3_pick rc $?" >> $LOG/goal_pick13.log ) &
wait
