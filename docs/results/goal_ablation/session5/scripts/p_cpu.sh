#!/bin/bash
# the cpu-recipe prior trajectory: vq_base, 1200 episodes, long, checkpoints every 500 (resumable: rerun the script)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code
cd /work/gq/code
D=/work/gq/data
R=""; [ -d /work/gq/runs/p_cpu ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_base --dataset $D/sim400 $D/sim800s1 --preset small \
   --steps 2400 --batch-size 32 --last-frame-goal --hflip --save-every 500 --eval-every 500 --keep-checkpoints 20 \
   --out /work/gq/runs/p_cpu --no-progress $R
