#!/bin/bash
# Session 13: the missing seeds of session 12's 2,400-episode rows (seed 2 of oracle and ours, seeds 1 and 2 of the
# CVAE, Pix2Pix, curiosity and no goals), with session 12's row.sh from the same pinned snapshot (7499d3b) and the
# same goal models (/work/s12/demo's prior, /work/s12/cvae, /work/s12/pix2pix), two rows at a time on the 2 cores.
export CODE=${CODE:-/work/gq/code13} EPISODES=2400 PER_ROUND=300
ROW=$CODE/docs/results/learner/scripts/session12/row.sh; LOG=/work/s12/logs
row() { SEED=$3 bash $ROW $1 $2 > $LOG/$1.log 2>&1; echo "$1 rc $?" >> $LOG/queue13.log; }
( row oracle_x3_s2 oracle 2; row none_x3_s1 none 1; row cvae_x3_s1 cvae:/work/s12/cvae/model 1
  row pix2pix_x3_s2 pix2pix:/work/s12/pix2pix/model 2; row curiosity_x3_s2 curiosity 2 ) &
( row ours_x3_s2 ours:/work/s12/demo/runs/prior/policy 2; row pix2pix_x3_s1 pix2pix:/work/s12/pix2pix/model 1
  row curiosity_x3_s1 curiosity 1; row none_x3_s2 none 2; row cvae_x3_s2 cvae:/work/s12/cvae/model 2 ) &
wait
