#!/bin/bash
# 2400 more held-out-object episodes (seed 2), resumable: rerun
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code7
cd /work/gq/code7
D=/work/gq/data
R=""; [ -d $D/sim2400s2 ] && R="--resume"
[ -f $D/sim2400s2/.done ] || { /work/main/.venv/bin/python -m affordhub.cli simdata $D/sim2400s2 --episodes 2400 --seed 2 --workers 1 --image-format png --exclude-eval-objects --no-progress $R && touch $D/sim2400s2/.done; }
