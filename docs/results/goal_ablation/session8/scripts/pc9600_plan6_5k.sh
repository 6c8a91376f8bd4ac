#!/bin/bash
# pc9600_plan6 continued from its step-3000 checkpoint to 5000 steps, in a copy (runs/pc9600_plan6_5k), same code and options (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code8
cd /work/gq/code8
D=/work/gq/data
SRC=/work/gq/runs/pc9600_plan6 OUT=/work/gq/runs/pc9600_plan6_5k
while [ ! -f $SRC/summary.json ]; do sleep 10; done
if [ ! -d $OUT ]; then
  mkdir -p $OUT/checkpoints && cp -r $SRC/checkpoints/step-0003000 $OUT/checkpoints/ && printf step-0003000 > $OUT/checkpoints/latest && cp $SRC/metrics.jsonl $OUT/
fi
/usr/bin/time -v /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/vq_cell --dataset $D/sim400 $D/sim800s1 $D/sim2400s2 $D/sim6000s3 --preset small \
   --steps 5000 --batch-size 32 --start-goal 0.5 --hflip --set prior_plan_cells=6 --save-every 250 --eval-every 250 --keep-checkpoints 20 \
   --out $OUT --no-progress --resume
