#!/bin/bash
# session 8: cell-local VQ-VAE variants on 1200 episodes, 1500 steps: $1 = cs (codebook 1024, --channel-shuffle) or cb2048 (codebook 2048)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data
case $1 in
  cs) extra="--set codebook_size=1024 --channel-shuffle";;
  cb2048) extra="--set codebook_size=2048";;
esac
/usr/bin/time -f "vqvae wall %e s" /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 $D/sim800s1 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true $extra --out /work/gq/runs/vq_cell4_$1 --no-progress
