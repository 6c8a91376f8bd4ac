#!/bin/bash
# Session 23: two more seeds (3, 4) of the one-head pair of session 21: the measured table's learner with goals from
# the pointer1200 prior, with `--goal-clearance 0.07` (session 20's rows_clearance.sh, /work/s20/code20a) and without
# it (session 19's rows_e3.sh, /work/s15/code15b), so the one-head comparison is paired over five seeds as the
# ensemble's is. Two rows at a time on the 2 cores: both rows of seed 3, then both of seed 4.
set -e
S=/work/main/docs/results/learner/scripts
for SEED in 3 4; do
  TAG=ptr1200_c7 EXTRA="--goal-clearance 0.07" SEEDS=$SEED bash $S/session20/rows_clearance.sh &
  TAG=ptr1200 EXTRA="" SEEDS=$SEED bash $S/session19/rows_e3.sh &
  wait
done
