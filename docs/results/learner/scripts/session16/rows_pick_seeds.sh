#!/bin/bash
# Session 16: the missing seeds of the one-head goal_pick rows: the demo prior at seed 2 (seeds 0 and 1: sessions
# 13 and 15) and oracle goals at seed 1 (seed 0: session 13); both at once, session 12's row.sh from session 15's
# pinned snapshot.
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 TARGETS=goal_pick
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s16/logs
SEED=2 bash $ROW ours_pick_s2 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_pick_s2.log 2>&1 &
SEED=1 bash $ROW oracle_pick_s1 oracle > $LOG/oracle_pick_s1.log 2>&1 &
wait
