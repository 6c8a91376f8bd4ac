#!/bin/bash
# session 6's pc3600_plan6 continued from its step-1500 checkpoint to 3000 steps, in a copy (runs/pc3600_plan6_3k), same code and options:
# the 3600-episode counterpart of pc9600_plan6 at 2000-3000 steps (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code8
cd /work/gq/code8
D=/work/gq/data
SRC=/work/gq/runs/pc3600_plan6 OUT=/work/gq/runs/pc3600_plan6_3k
if [ ! -d $OUT ]; then
  mkdir -p $OUT/checkpoints && cp -r $SRC/checkpoints/step-0001500 $OUT/checkpoints/ && printf step-0001500 > $OUT/checkpoints/latest && cp $SRC/metrics.jsonl $OUT/
fi
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 --preset small \
   --steps 3000 --batch-size 32 --start-goal 0.5 --hflip --set prior_plan_cells=6 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out $OUT --no-progress --resume
