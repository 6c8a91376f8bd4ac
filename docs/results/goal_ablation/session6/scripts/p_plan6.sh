#!/bin/bash
# prior p_plan6: vq_base, 1200 episodes, (frame of the first 0.5 s, last frame) pairs mirrored half the time --set prior_plan_cells=6 (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code7
cd /work/gq/code7
D=/work/gq/data
while [ ! -f /work/gq/runs/vq_base/summary.json ]; do sleep 10; done
R=""; [ -d /work/gq/runs/p_plan6 ] && R="--resume"
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_base --dataset $D/sim400 $D/sim800s1 --preset small \
   --steps 1500 --batch-size 32 --start-goal 0.5 --hflip --set prior_plan_cells=6 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out /work/gq/runs/p_plan6 --no-progress $R
