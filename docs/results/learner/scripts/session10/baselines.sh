#!/bin/bash
cd /work/gq/code10b
export OMP_NUM_THREADS=1 PYTHONPATH=/work/gq/code10b PATH=/work/main/.venv/bin:$PATH
for kind in cvae pix2pix; do
  start=$(date +%s)
  nice -n 10 affordhub train $kind --dataset /work/gq/demo10/data/sim --steps 1500 --seed 0 --out /work/s10/$kind --no-progress > /work/s10/train_$kind.log 2>&1
  echo "$kind rc $? wall $(( $(date +%s) - start )) s" >> /work/s10/train_$kind.log
done
