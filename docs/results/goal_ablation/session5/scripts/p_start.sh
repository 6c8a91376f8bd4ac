#!/bin/bash
# prior on (frame of the first 0.5 s, last frame) pairs, vq_base, 1200 episodes (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code2
cd /work/gq/code2
D=/work/gq/data
R=""; [ -d /work/gq/runs/p_start ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_base --dataset $D/sim400 $D/sim800s1 --preset small \
   --steps 4000 --batch-size 32 --start-goal 0.5 --hflip --save-every 500 --eval-every 500 --keep-checkpoints 20 \
   --out /work/gq/runs/p_start --no-progress $R
