#!/bin/bash
# Session 21: the rows' summary (session 16's summarize.py) and what their buffers hold (session 19's buffer_moves.py
# and push_follow.py) into docs/results/learner/session21/.
set -e
HERE=$(cd "$(dirname "$0")" && pwd)
OUT=$HERE/../../session21
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/s20/code20a}
PY=/work/main/.venv/bin/python
RUNS="$(for s in 0 1 2; do echo /work/s12/ours_ptr1200_c7_s$s; done) \
$(for tag in c7_e3 e3; do for s in 3 4; do echo /work/s12/ours_ptr1200_${tag}_s$s; done; done)"
mkdir -p $OUT
$PY $HERE/../session16/summarize.py $OUT $RUNS
$PY $HERE/../session19/buffer_moves.py 0.05 $RUNS > $OUT/buffer_moves.jsonl
$PY $HERE/../session19/push_follow.py 2400 $RUNS > $OUT/push_follow.jsonl
