#!/bin/bash
# relabelled BC (keypoint_state, k=4, seed 1, 6000 updates) on 150 noisy-expert demonstrations, then 25 trials per test goal
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/main
cd /work/scratch7/noisy
for n in 0.02 0.1; do
  [ -f bc_noise$n/row.json ] && continue
  DATA=/work/scratch7/noisy/noisy_$n.npz SEED=1 CHUNK=4 UPDATES=6000 /usr/bin/time -f "%e s wall" nice -n 10 /work/main/.venv/bin/python bc.py bc_noise$n > bc_noise$n.log 2>&1
done
