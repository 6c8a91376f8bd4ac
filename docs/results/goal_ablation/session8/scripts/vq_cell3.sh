#!/bin/bash
# session 8: a third cell-local VQ-VAE: 3600 episodes, 3000 steps, codebook 1024 (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data
R=""; [ -d /work/gq/runs/vq_cell3 ] && R="--resume"
/usr/bin/time -f "vqvae wall %e s" /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 --preset small --steps 3000 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true --set codebook_size=1024 --save-every 750 --keep-checkpoints 6 --out /work/gq/runs/vq_cell3 --no-progress $R
