#!/bin/bash
# VQ-VAE without residual blocks (receptive field 38 px instead of 70): codes that depend on their own cell (resumable)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code2
cd /work/gq/code2
D=/work/gq/data
R=""; [ -d /work/gq/runs/vq_local ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_num_res_blocks=0 --out /work/gq/runs/vq_local --no-progress $R
