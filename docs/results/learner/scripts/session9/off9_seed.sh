#!/bin/bash
# session 9: offline contact BC (session 8's setting) with a second seed: bash off9_seed.sh BUFFER_RUN OUT SEED
# (run from a copy of session 8's offline_bc.py with the BC_SEED lines it now has, at scripts_learner/session9/)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code17 BC_SEED=$3
cd /work/gq/code17
/usr/bin/time -f "offline wall %e s" nice -n 5 /work/main/.venv/bin/python scripts_learner/session8/offline_bc.py $1 $2 contact 0.005 0
