#!/bin/bash
# Session 24: do twice the BC updates rescue the 800-episode rows of the one-command measured table? One row (GOALS,
# seed 0) exactly as `experiment table2` in docs/results/table2_measured_session24 explored it (its goal models and
# encoder, 800 episodes, 200 per round, the measured learner), but 600 BC updates per round instead of 300; then
# Table II's evaluation on the same trials (25 per test goal, seed 0; session 6's script: this session's first try,
# `affordhub eval`, still ran position-mode episodes for the task's full length, fixed since). Run two side by side.
set -e
NAME=$1; GOALS=$2; RUN=/work/s24/table2_measured; OUT=/work/s24/updates/$NAME
export PATH=/work/s24/clone/.venv/bin:$PATH
start=$(date +%s)
affordhub explore --goals "$GOALS" --encoder $RUN/runs/prior/policy --head keypoint_state --action-chunk 4 \
  --episodes 800 --episodes-per-round 200 --updates-per-round 600 --random-waypoint-prob 0.5 --waypoint-targets goal \
  --bc-tuples waypoint --seed 0 --workers 1 --no-dataset --no-progress --out $OUT
mid=$(date +%s)
TRIALS=25 python /work/main/docs/results/learner/scripts/session6/eval_policy.py $OUT/policy $OUT  # -> $OUT/result.json
end=$(date +%s)
echo "{\"name\": \"$NAME\", \"goals\": \"$GOALS\", \"explore_train_s\": $((mid-start)), \"eval_s\": $((end-mid)), \"load\": \"$(cut -d' ' -f1-3 /proc/loadavg)\"}" > $OUT/timing.json
