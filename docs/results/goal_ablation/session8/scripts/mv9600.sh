#!/bin/bash
# session 8: the move-goal prior (prior_move_radius=4, plan 6) on vq_cell, 9600 episodes of first-last pairs (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code12
cd /work/gq/code12
D=/work/gq/data
R=""; [ -d /work/gq/runs/mv9600 ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 $D/sim6000s3 --preset small \
   --steps 2000 --batch-size 32 --first-last-goal --hflip --set prior_plan_cells=6 --set prior_move_radius=4 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/mv9600 --no-progress $R
