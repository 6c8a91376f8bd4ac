#!/bin/bash
# session 9: session 8's offline contact BC (6,000 updates, fresh head) on the ours9_e05 buffer (goals from the cpu9 model), then Table II's evaluation
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code17
cd /work/gq/code17
/usr/bin/time -f "offline wall %e s" nice -n 5 /work/main/.venv/bin/python scripts_learner/session8/offline_bc.py /work/scratch_learner9/ours9_e05 /work/scratch_learner9/off_ours9_contact contact 0.005 0
