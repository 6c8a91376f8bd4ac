#!/bin/bash
# Session 18: the seed-2 rows that sessions 15-16 left out, the three at once on the 2 cores, session 12's row.sh
# from session 15's pinned snapshot (as sessions 15-17's rows): oracle goals with goal_pick (seeds 0 and 1: sessions
# 13 and 16), and the ensemble of 3 heads with the measured table's `goal` targets for ours (demo prior) and oracle
# goals (seeds 0 and 1: sessions 14 and 15).
export CODE=${CODE:-/work/s15/code15b} EPISODES=2400 PER_ROUND=300 UPDATES=300 SEED=2
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s18/logs
TARGETS=goal_pick bash $ROW oracle_pick_s2 oracle > $LOG/oracle_pick_s2.log 2>&1 &
EXTRA="--ensemble 3" bash $ROW ours_e3_s2 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_e3_s2.log 2>&1 &
EXTRA="--ensemble 3" bash $ROW oracle_e3_s2 oracle > $LOG/oracle_e3_s2.log 2>&1 &
wait
