#!/bin/bash
# session 9: session 7's exploration row (300 episodes, all tuples, final-frame relabelling) with goals from the cpu9 model (16x16 move prior); resumable
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code17 SCRATCH=/work/scratch_learner9
cd /work/gq/code17
/usr/bin/time -f "row wall %e s" nice -n 5 /work/main/.venv/bin/python scripts_learner/session7/run_row.py ours9_e05 ours:/work/gq/runs/cpu9/prior/policy final
