#!/bin/bash
# Session 15: the demo recipe's prior (the `small` recipe's `affordhub train prior` line) on the demo's VQ-VAE and
# simulated data, as a control (no pointer; reproduces the demo's prior: held-out offset 8.416, plan 3.188 bits)
# and with the destination pointer. The demo's folders come from `affordhub demo --out /work/s12/demo --workers 1`.
export OMP_NUM_THREADS=1
for v in control pointer; do
  extra=""; [ $v = pointer ] && extra="--set prior_move_pointer=true"
  affordhub train prior --vqvae /work/s12/demo/runs/vqvae --dataset /work/s12/demo/data/sim --preset small \
    --steps ${STEPS:-100} --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 \
    $extra --seed 0 --no-progress --out /work/s15/priors/$v > /work/s15/logs/prior_$v.log 2>&1 &
done
wait
