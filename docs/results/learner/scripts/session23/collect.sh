#!/bin/bash
# Session 23: the summary of rows.sh's four rows (session 16's summarize.py) and what their buffers hold (session 19's
# buffer_moves.py and push_follow.py) into docs/results/learner/session23/.
set -e
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=$HERE/../../session23
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/s20/code20a}
PY=/work/main/.venv/bin/python
RUNS="$(for tag in ptr1200 ptr1200_c7; do for s in 3 4; do echo /work/s12/ours_${tag}_s$s; done; done)"
mkdir -p $OUT
$PY $HERE/../session16/summarize.py $OUT $RUNS
$PY $HERE/../session19/buffer_moves.py 0.05 $RUNS > $OUT/buffer_moves.jsonl
$PY $HERE/../session19/push_follow.py 2400 $RUNS > $OUT/push_follow.jsonl
