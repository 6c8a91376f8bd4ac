#!/bin/bash
# Session 16: session 15's destination-pointer prior (train_pointer_prior.sh there: the demo recipe's prior line on
# the demo's VQ-VAE and simulated data, plus the pointer) trained 300 steps instead of 100.
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/wt/s16}
/work/main/.venv/bin/affordhub train prior --vqvae /work/s12/demo/runs/vqvae --dataset /work/s12/demo/data/sim \
  --preset small --steps ${STEPS:-300} --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 \
  --set prior_move_radius=8 --set prior_move_pointer=true --seed 0 --no-progress --out /work/s16/priors/pointer${STEPS:-300}
