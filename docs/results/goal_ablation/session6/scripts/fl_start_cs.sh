#!/bin/bash
# prior fl_start_cs: vq_cell, 3600 episodes, (first frame, last frame) pairs, mirrored half the time, channel orders shuffled  (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code9
cd /work/gq/code9
D=/work/gq/data
R=""; [ -d /work/gq/runs/fl_start_cs ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 --preset small \
   --steps 1500 --batch-size 32 --first-last-goal --hflip --channel-shuffle  --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/fl_start_cs --no-progress $R
