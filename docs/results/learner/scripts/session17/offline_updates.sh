#!/bin/bash
# Session 17: more updates on the larger buffer, offline: a fresh keypoint_state head on ours_7200_s0's 7,200
# exploration episodes (the last 100 held out), session 14's offline_bc.py, 2,400 updates (the rows' count) against
# 7,200; both at once, from the pinned snapshot of main at 6895fd3.
export CODE=${CODE:-/work/s17/code17}
cd $CODE
export OMP_NUM_THREADS=1 PYTHONPATH=$CODE MUJOCO_GL=egl PATH=/work/main/.venv/bin:$PATH
OFFLINE=/work/main/docs/results/learner/scripts/session14/offline_bc.py; LOG=/work/s17/logs
for UPDATES in 2400 7200; do
  UPDATES=$UPDATES python $OFFLINE /work/s12/ours_7200_s0 /work/s17/offline/s0_u$UPDATES > $LOG/offline_s0_u$UPDATES.log 2>&1 &
done
wait
