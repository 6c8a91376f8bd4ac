#!/bin/bash
# prior on the cell-local VQ-VAE, start pairs, 1200 episodes (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code2
cd /work/gq/code2
D=/work/gq/data
R=""; [ -d /work/gq/runs/p_cell_start ] && R="--resume"
while [ ! -f /work/gq/runs/vq_cell/summary.json ]; do sleep 10; done
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 --preset small \
   --steps 3000 --batch-size 32 --start-goal 0.5 --hflip --save-every 500 --eval-every 500 --keep-checkpoints 20 \
   --out /work/gq/runs/p_cell_start --no-progress $R
