#!/bin/bash
# Session 21: seven rows at once on the 2 cores, all from the pinned snapshots of the rows they are compared with.
# - The measured table's learner (one head) with `--goal-clearance 0.07`, seeds 0-2 (session 20's rows_clearance.sh,
#   /work/s20/code20a), against session 19's one-head pointer1200 rows (ours_ptr1200_s*, /work/s15/code15b).
# - Two more seeds (3, 4) of session 20's ensemble rows, with the option (rows_clearance.sh) and without it (session
#   19's rows_e3.sh), so the ensemble comparison is paired over five seeds.
set -e
S=/work/main/docs/results/learner/scripts
TAG=ptr1200_c7 EXTRA="--goal-clearance 0.07" bash $S/session20/rows_clearance.sh &
SEEDS="3 4" bash $S/session20/rows_clearance.sh &
SEEDS="3 4" bash $S/session19/rows_e3.sh &
wait
