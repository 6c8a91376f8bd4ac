#!/bin/bash
# Session 18: the code before the exploration-step speed-ups (BEFORE, a checkout of e0bb929) against this one
# (AFTER, default the current directory), both timed by AFTER's benchmarks/explore.py, alternating before / after,
# twice, with the measured table's learner and with the paper's head. Run on a quiet machine from the repo root:
#   MODEL=demo_out/runs/prior/policy BEFORE=/tmp/before PYTHON=.venv/bin/python OUT=ab bash THIS
export MUJOCO_GL=egl OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
B=${AFTER:-$PWD}/benchmarks/explore.py; M=${MODEL:?the affordance policy folder}
TABLE="--head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal"
mkdir -p ${OUT:-ab}
for run in 1 2; do
  for lib in before:${BEFORE:?a checkout of the code before, e.g. git worktree add /tmp/before e0bb929} after:${AFTER:-$PWD}; do
    name=${lib%%:*}; path=${lib#*:}
    PYTHONPATH=$path /usr/bin/time -f "wall %e s" ${PYTHON:-python} $B --model $M --episodes 12 --steps 15 --repeats 3 $TABLE > ${OUT:-ab}/table_${name}_$run.txt 2>&1
    PYTHONPATH=$path /usr/bin/time -f "wall %e s" ${PYTHON:-python} $B --model $M --episodes 12 --steps 15 --repeats 3 > ${OUT:-ab}/paper_${name}_$run.txt 2>&1
  done
done
