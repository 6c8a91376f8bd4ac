#!/bin/bash
cd /work/gq/code10b
export OMP_NUM_THREADS=1 PYTHONPATH=/work/gq/code10b PATH=/work/main/.venv/bin:$PATH
start=$(date +%s)
affordhub experiment table2 --out /work/s10/t2small_goal --budget small --workers 1 --model /work/gq/demo10/runs/prior/policy --cvae /work/s10/cvae/model --pix2pix /work/s10/pix2pix/model --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal --no-progress > /work/s10/t2small_goal.log 2>&1
echo "rc $? wall $(( $(date +%s) - start )) s" >> /work/s10/t2small_goal.log
