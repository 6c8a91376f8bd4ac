#!/bin/bash
# Session 13: the scripted expert and random actions on Table II's trials (session 6's eval_policy.py: position
# mode, 25 trials per test goal, evaluation seed 0, as every row of row.sh) -> /work/s12/{scripted,random}_ref.
cd ${CODE:-/work/gq/code13}
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/gq/code13}
for policy in scripted random; do
  mkdir -p /work/s12/${policy}_ref
  TRIALS=25 /work/main/.venv/bin/python docs/results/learner/scripts/session6/eval_policy.py $policy /work/s12/${policy}_ref
done
