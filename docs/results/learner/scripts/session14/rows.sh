#!/bin/bash
# Session 14: session 12's 2,400-episode rows (seed 0) with an ensemble of 3 keypoint_state heads (--ensemble 3),
# from the pinned snapshot of 39e7dfa (/work/s14/code14), the same goal models and untrained encoder as sessions
# 12-13; the three rows at once on the 2 cores.
export CODE=${CODE:-/work/s14/code14} EPISODES=2400 PER_ROUND=300 UPDATES=300 SEED=0 EXTRA="--ensemble 3"
ROW=/work/main/docs/results/learner/scripts/session12/row.sh; LOG=/work/s14/logs
bash $ROW ours_e3 ours:/work/s12/demo/runs/prior/policy > $LOG/ours_e3.log 2>&1 &
bash $ROW oracle_e3 oracle > $LOG/oracle_e3.log 2>&1 &
bash $ROW pix2pix_e3 pix2pix:/work/s12/pix2pix/model > $LOG/pix2pix_e3.log 2>&1 &
wait
