#!/bin/bash
# session 9: the demo with the `small` recipe at 16x16 (cell-local 4-px codes, codebook 1024, radius 8, 100 prior steps); resumable
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code16
cd /work/gq/code16
R=""; [ -d /work/gq/runs/demo9 ] && R="--resume"
/usr/bin/time -f "demo wall %e s" nice -n 5 /work/main/.venv/bin/python -m affordhub.cli demo --out /work/gq/runs/demo9 $R
