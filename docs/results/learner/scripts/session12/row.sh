#!/bin/bash
# NAME GOALS: one session 12 row (explore + BC on the waypoint-chunk starts, then Table II's evaluation) from the
# pinned snapshot ${CODE:-/work/gq/code12a}. Session 11's recipe (row2.sh there); EPISODES / PER_ROUND / UPDATES /
# TARGETS / SEED env vars, and EXTRA for further explore options (e.g. "--bc-shift 4"); EXPLORE for another command
# taking `affordhub explore`'s arguments (session 20).
set -e
cd ${CODE:-/work/gq/code12a}
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/gq/code12a} PATH=/work/main/.venv/bin:$PATH
NAME=$1; GOALS=$2; OUT=/work/s12/$NAME
EPISODES=${EPISODES:-800}; PER_ROUND=${PER_ROUND:-100}; UPDATES=${UPDATES:-300}
start=$(date +%s)
${EXPLORE:-affordhub explore} --goals "$GOALS" --encoder /work/s12/encoder_untrained --head keypoint_state --action-chunk 4 \
  --episodes $EPISODES --episodes-per-round $PER_ROUND --updates-per-round $UPDATES --batch-size 128 \
  --noise-std 0.5 --noise-mode step --random-waypoint-prob 0.5 --waypoint-targets ${TARGETS:-goal} --bc-tuples waypoint \
  --relabel final --seed ${SEED:-0} --workers 1 --no-dataset --no-progress $EXTRA --out $OUT
mid=$(date +%s)
TRIALS=25 python docs/results/learner/scripts/session6/eval_policy.py $OUT/policy $OUT
end=$(date +%s)
echo "{\"name\": \"$NAME\", \"goals\": \"$GOALS\", \"episodes\": $EPISODES, \"per_round\": $PER_ROUND, \"updates\": $UPDATES, \"extra\": \"$EXTRA\", \"explore_train_s\": $((mid-start)), \"eval_s\": $((end-mid)), \"load\": \"$(cut -d' ' -f1-3 /proc/loadavg)\"}" > $OUT/timing.json
