#!/bin/bash
# prior pc9600_plan6: pc3600_plan6 exactly (same code a1127bb in code8, vq_cell, start-0.5 s pairs mirrored half the time,
# --set prior_plan_cells=6, batch 32, save/eval every 250), on 9600 episodes (+ sim6000s3), 3000 steps (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code8
cd /work/gq/code8
D=/work/gq/data
while [ ! -f $D/sim6000s3/.done ]; do sleep 10; done
R=""; [ -d /work/gq/runs/pc9600_plan6 ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 $D/sim6000s3 --preset small \
   --steps 3000 --batch-size 32 --start-goal 0.5 --hflip --set prior_plan_cells=6 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/pc9600_plan6 --no-progress $R
