#!/bin/bash
# base interaction rate, untrained keypoint_state head, 100 episodes, 0 updates: NAME GOALS TARGETS EPS
cd /work/gq/code10b
export OMP_NUM_THREADS=1 PYTHONPATH=/work/gq/code10b
name=$1; goals=$2; targets=$3; eps=$4
start=$(date +%s)
/work/main/.venv/bin/affordhub explore --goals $goals --encoder /work/s10/encoder_untrained --head keypoint_state \
  --action-chunk 4 --episodes 100 --episodes-per-round 10 --updates-per-round 0 --noise-std 0.5 --noise-mode step \
  --random-waypoint-prob $eps --waypoint-targets $targets --seed 0 --workers 1 --no-dataset --no-progress --out /work/s10/base_$name > /work/s10/base_$name.log 2>&1
echo "$name wall $(( $(date +%s) - start )) s" >> /work/s10/base_$name.log
