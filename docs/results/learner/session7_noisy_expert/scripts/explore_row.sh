#!/bin/bash
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/main SCRATCH=/work/scratch7/rows NOISE_STD=0.05 EPS=0.5
cd /work/main
nice -n 10 /work/main/.venv/bin/python docs/results/learner/scripts/session7/run_row.py oracle_n005_e05 oracle
