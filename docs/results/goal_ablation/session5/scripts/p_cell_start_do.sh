#!/bin/bash
# prior on the cell-local VQ-VAE, start pairs, dropout 0.2 (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code2
cd /work/gq/code2
D=/work/gq/data
R=""; [ -d /work/gq/runs/p_cell_start_do ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 --preset small \
   --steps 1500 --batch-size 32 --start-goal 0.5 --hflip --set prior_dropout=0.2 --save-every 500 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/p_cell_start_do --no-progress $R
