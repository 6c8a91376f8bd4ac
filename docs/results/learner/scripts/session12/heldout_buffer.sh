#!/bin/bash
# A held-out buffer for heldout.py: 200 oracle-goal exploration episodes of seed 1 (scenes, noise and goals none of
# the seed-0 rows saw), no BC updates, the rows' exploration options; from the pinned snapshot ${CODE:-/work/gq/code13}.
set -e
cd ${CODE:-/work/gq/code13}
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/gq/code13} PATH=/work/main/.venv/bin:$PATH
affordhub explore --goals oracle --encoder /work/s12/encoder_untrained --head keypoint_state --action-chunk 4 \
  --episodes 200 --episodes-per-round 100 --updates-per-round 0 --batch-size 128 \
  --noise-std 0.5 --noise-mode step --random-waypoint-prob 0.5 --waypoint-targets goal --bc-tuples waypoint \
  --relabel final --seed 1 --workers 1 --no-dataset --no-progress --out /work/s12/heldout_oracle_s1
