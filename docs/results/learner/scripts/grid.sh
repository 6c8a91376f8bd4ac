#!/bin/bash
# The learner comparison: one run at a time, 1 worker, niced, single-threaded.
cd /work/wt/learner
export OMP_NUM_THREADS=1 PYTHONPATH=/work/wt/learner
EPISODES=${EPISODES:-150}
for spec in "$@"; do
  IFS=: read goals head relabel <<< "$spec"
  run=/work/scratch_learner/grid/${goals}_${head}_${relabel}_${EPISODES}
  start=$(date +%s)
  echo "== $spec start $(date -u +%T) load $(cut -d' ' -f1-3 /proc/loadavg)"
  nice -n 10 /work/main/.venv/bin/affordhub explore --goals $goals --encoder /work/scratch_learner/encoder \
    --episodes $EPISODES --episodes-per-round 10 --updates-per-round 40 --batch-size 128 --noise-std 0.5 \
    --head $head --relabel $relabel --seed 0 --workers 1 --no-dataset --no-progress --out $run --resume 2>&1 | tail -2
  mid=$(date +%s)
  nice -n 10 /work/main/.venv/bin/python /work/scratch_learner/evaluate_run.py $run/policy $run 2>&1 | tail -1
  end=$(date +%s)
  echo "{\"explore_s\": $((mid-start)), \"eval_s\": $((end-mid)), \"load_end\": \"$(cut -d' ' -f1-3 /proc/loadavg)\"}" > $run/timing.json
  echo "== $spec explore $((mid-start)) s, eval $((end-mid)) s, load $(cut -d' ' -f1-3 /proc/loadavg)"
done
