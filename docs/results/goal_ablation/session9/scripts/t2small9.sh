#!/bin/bash
# session 9: experiment table2 --budget small with the recipe-trained affordance model (code of c8f1dc7); resumable
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code18
cd /work/gq/code18
R=""; [ -d /work/gq/runs/t2small9 ] && R="--resume"
/usr/bin/time -f "table2 wall %e s" /work/main/.venv/bin/python -m affordhub.cli experiment table2 --out /work/gq/runs/t2small9 --budget small --workers 2 --no-progress $R
