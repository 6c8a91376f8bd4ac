#!/bin/bash
# Session 24: the measured table's learner as one `experiment table2 --budget full` command, its exploration resized
# to 800 episodes per row (4 rounds of 200, 300 BC updates each) so that it fits the full budget's 2 hours; in a fresh
# clone of 6db7a17 after `make install`, on the quiet 2-core machine.
cd /work/s24/clone
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
( time .venv/bin/affordhub experiment table2 --out /work/s24/table2_measured --budget full \
    --episodes 800 --episodes-per-round 200 --updates-per-round 300 \
    --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal --bc-tuples waypoint \
    --workers 2 --no-progress ) 2>&1
echo "rc $? end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
