#!/bin/bash
# Session 19: the ensemble of 3 heads with the measured table's recipe (`goal` targets) and goals from session 16's
# destination-pointer prior on 1,200 simulated episodes (400 steps, /work/s16/priors/pointer1200: session 16's
# pointer_prior_1200.sh), seeds 0-2, from session 15's pinned snapshot: session 12's row.sh, as the ensemble rows of
# sessions 14, 15 and 18 with the demo's prior (ours_e3_s*) and with oracle goals (oracle_e3_s*).
# Run as three jobs (seed 0 first, seeds 1-2 about 13 minutes later, SEEDS=0 and SEEDS="1 2"), the three at once on
# the 2 cores. The one-head rows: `SEEDS=S TAG=ptr1200 EXTRA="" rows_e3.sh`, each seed started when the ensemble row
# of that seed had finished (so three rows ran at a time throughout).
set -e
ROW=/work/main/docs/results/learner/scripts/session12/row.sh
PRIOR=${PRIOR:-/work/s16/priors/pointer1200/policy}
TAG=${TAG:-ptr1200_e3}
EXTRA=${EXTRA---ensemble 3}
mkdir -p /work/s19/logs
for SEED in ${SEEDS:-0 1 2}; do
  CODE=/work/s15/code15b EPISODES=2400 PER_ROUND=300 SEED=$SEED EXTRA="$EXTRA" \
    bash $ROW ours_${TAG}_s$SEED "ours:$PRIOR" > /work/s19/logs/ours_${TAG}_s$SEED.log 2>&1 &
done
wait
