#!/bin/bash
# Session 26: what a row's LeRobot dataset export costs. A 100-episode exploration with the measured table's learner
# (1 worker, no dataset), then its export timed alone (session 26, quiet machine: 17.3 s, 0.17 s an episode).
#   docs/results/learner/scripts/session26/export_time.sh PRIOR_POLICY OUT
set -e
prior=$1 out=$2
MUJOCO_GL=egl OMP_NUM_THREADS=1 affordhub explore --goals ours:$prior --encoder $prior --episodes 100 \
  --episodes-per-round 50 --updates-per-round 75 --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 \
  --waypoint-targets goal --bc-tuples waypoint --workers 1 --seed 0 --no-progress --no-dataset --out $out/run
MUJOCO_GL=egl python -c "
import time, sys
from affordhub.exploration.dataset import export_dataset
start = time.perf_counter()
report = export_dataset(sys.argv[1], out=sys.argv[2], progress=False)
print(f'export of {report.episodes_written} episodes: {time.perf_counter() - start:.1f} s')
" $out/run $out/dataset
