#!/bin/bash
# Session 16: the destination-pointer prior on three times the data: 1,200 simulated episodes (the `cpu` recipe's
# simdata line) and the `cpu` recipe's prior line (400 steps) plus the pointer, on the demo's VQ-VAE (as session 15's
# pointer prior, which was trained on the demo's 400 episodes for 100 steps and overfits beyond: train_pointer_prior_300.sh).
set -e
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/wt/s16} PATH=/work/main/.venv/bin:$PATH
[ -f /work/s16/data/sim1200/meta/info.json ] || affordhub simdata /work/s16/data/sim1200 --episodes 1200 --workers 1 \
  --exclude-eval-objects --image-format png --no-progress
affordhub train prior --vqvae /work/s12/demo/runs/vqvae --dataset /work/s16/data/sim1200 --preset small --steps 400 \
  --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 \
  --set prior_move_pointer=true --seed 0 --no-progress --out /work/s16/priors/pointer1200
