#!/bin/bash
# VQ-VAE with cell-local codes (resumable)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code7
cd /work/gq/code7
D=/work/gq/data
R=""; [ -d /work/gq/runs/vq_cell ] && R="--resume"
[ -f /work/gq/runs/vq_cell/summary.json ] || /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true --out /work/gq/runs/vq_cell --no-progress $R
