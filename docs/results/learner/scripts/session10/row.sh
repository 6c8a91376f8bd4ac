#!/bin/bash
# NAME GOALS [env vars]: one row from the pinned snapshot /work/gq/code10b
cd /work/gq/code10b
export OMP_NUM_THREADS=1 PYTHONPATH=/work/gq/code10b PATH=/work/main/.venv/bin:$PATH
nice -n 5 python docs/results/learner/scripts/session10/run_row.py "$@" > /work/s10/row_$1.log 2>&1
