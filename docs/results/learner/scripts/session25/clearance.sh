#!/bin/bash
# Session 25: the measured table's learner at 800 episodes (session 24's one-command size) with `--goal-clearance
# 0.07` (sessions 20-23: a goal that puts its object next to another one is drawn again); ours, seeds 0 and 1, on
# session 24's goal models; the same evaluation trials as session 24's table.
G=/work/s24/table2_measured/runs
cd /work/wt/s25
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
( time PYTHONPATH=/work/wt/s25 .venv/bin/affordhub experiment table2 --out /work/s25/clearance --budget full --seeds 2 \
    --episodes 800 --episodes-per-round 200 --updates-per-round 300 \
    --model $G/prior/policy --cvae $G/cvae/model --pix2pix $G/pix2pix/model --methods ours --goal-clearance 0.07 \
    --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal --bc-tuples waypoint \
    --workers 2 --no-progress ) 2>&1
echo "rc $? end $(date -u +%FT%TZ)"
