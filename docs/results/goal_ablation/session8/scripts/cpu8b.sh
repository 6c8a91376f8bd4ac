#!/bin/bash
# session 8: the `cpu` recipe's prior (move goal, plan 6, radius 4, first-last pairs, 1000 steps) on 1200 episodes (sim400 + sim800s1),
# on vq_cell2's step-1500 checkpoint = the recipe's VQ-VAE (cell-local, codebook 1024, 1500 steps, batch 16, same data; no LR schedule) (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data O=/work/gq/runs/cpu8b
R=""; [ -d $O/prior ] && R="--resume"
/usr/bin/time -f "prior wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell2/checkpoints/step-0001500/pretrained_model --dataset $D/sim400 $D/sim800s1 --preset small --steps 1000 --batch-size 32 \
   --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=4 --save-every 250 --eval-every 250 --keep-checkpoints 8 --out $O/prior --no-progress $R
