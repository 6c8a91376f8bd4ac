#!/bin/bash
# 6000 more held-out-object episodes (seed 3), resumable: rerun
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code11
cd /work/gq/code11
D=/work/gq/data
R=""; [ -d $D/sim6000s3 ] && R="--resume"
[ -f $D/sim6000s3/.done ] || { /usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli simdata $D/sim6000s3 --episodes 6000 --seed 3 --workers 1 --image-format png --exclude-eval-objects --no-progress $R && touch $D/sim6000s3/.done; }
