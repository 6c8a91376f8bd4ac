#!/bin/bash
# session 8: a cell-local VQ-VAE with 4-px cells (16x16 codes, vq_num_downsamples 2), codebook 1024, 1200 episodes, 1500 steps
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data
/usr/bin/time -f "vqvae wall %e s" /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 $D/sim800s1 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true --set codebook_size=1024 --set vq_num_downsamples=2 --out /work/gq/runs/vq_cell5_16 --no-progress
