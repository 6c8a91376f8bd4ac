#!/bin/bash
# Session 20: session 19's rows (rows_e3.sh: session 12's row.sh, the measured table's recipe with `goal` targets,
# 2,400 episodes and 2,400 updates, goals from the pointer1200 prior, seeds 0-2) with `--goal-clearance 0.07`:
# goals that put their object 2.5-7 cm from another object are drawn again. The code is session 15's pinned snapshot
# (/work/s15/code15b) with only this option added (/work/s20/code20a: code15b patched with this session's diff of
# affordhub/commands/explore.py, affordhub/exploration/rollout.py and waypoints.py), so every other bit of the rows
# is that of the rows they are compared with.
# Ensemble rows: `rows_clearance.sh` (seeds 0-2 at once); one-head rows: `TAG=ptr1200_c7 EXTRA="--goal-clearance 0.07"`.
set -e
ROW=/work/main/docs/results/learner/scripts/session12/row.sh
PRIOR=${PRIOR:-/work/s16/priors/pointer1200/policy}
TAG=${TAG:-ptr1200_c7_e3}
EXTRA=${EXTRA---ensemble 3 --goal-clearance 0.07}
mkdir -p /work/s20/logs
for SEED in ${SEEDS:-0 1 2}; do
  CODE=/work/s20/code20a EPISODES=2400 PER_ROUND=300 SEED=$SEED EXTRA="$EXTRA" \
    bash $ROW ours_${TAG}_s$SEED "ours:$PRIOR" > /work/s20/logs/ours_${TAG}_s$SEED.log 2>&1 &
done
wait
