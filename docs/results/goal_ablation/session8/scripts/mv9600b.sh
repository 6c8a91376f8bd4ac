#!/bin/bash
# session 8: the move-goal prior on vq_cell2 (cell-local, codebook 1024, 1200 episodes, its step-1500 checkpoint), 9600 episodes of first-last pairs (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data
R=""; [ -d /work/gq/runs/mv9600b ] && R="--resume"
/usr/bin/time -f "prior wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell2/checkpoints/step-0001500/pretrained_model --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 $D/sim6000s3 --preset small \
   --steps 1500 --batch-size 32 --first-last-goal --hflip --set prior_plan_cells=6 --set prior_move_radius=4 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/mv9600b --no-progress $R
