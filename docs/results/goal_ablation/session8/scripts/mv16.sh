#!/bin/bash
# session 8: a move prior on 16x16 cell-local codes (vq_cell5_16), radius 8 (the same reach in pixels as radius 4 on 8x8), 1200 episodes, 400 steps
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data
/usr/bin/time -f "prior wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell5_16 --dataset $D/sim400 $D/sim800s1 --preset small --steps 400 --batch-size 32 \
   --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 --save-every 100 --eval-every 100 --keep-checkpoints 8 --out /work/gq/runs/mv16 --no-progress
