#!/bin/bash
# Session 19: the `small` recipe's plain move prior (no destination pointer) on three times the demo's passive data:
# session 16's 1,200 simulated episodes (pointer_prior_1200.sh makes them), the `cpu` recipe's 400 prior steps, on the
# demo's VQ-VAE. The same line as session 16's pointer1200 without `--set prior_move_pointer=true`.
set -e
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/main} PATH=/work/main/.venv/bin:$PATH
cd /tmp
affordhub train prior --vqvae /work/s12/demo/runs/vqvae --dataset /work/s16/data/sim1200 --preset small --steps 400 \
  --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 --seed 0 --no-progress \
  --out /work/s19/priors/plain1200
