#!/bin/bash
# Session 26: the measured table's learner as one `experiment table2 --budget full` command, its exploration resized
# to 1,200 episodes per row (6 rounds of 200, 300 BC updates each), without the rows' dataset exports
# (--no-datasets), so that it fits the full budget's 2 hours; in a fresh clone of 528365c after `make install`, on the
# quiet 2-core machine. Session 24 ran the same learner at 800 episodes with the exports: 97.8 min.
cd /work/s26/clone
echo "start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
( time .venv/bin/affordhub experiment table2 --out /work/s26/table2_measured --budget full \
    --episodes 1200 --episodes-per-round 200 --updates-per-round 300 \
    --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal --bc-tuples waypoint \
    --no-datasets --workers 2 --no-progress ) 2>&1
echo "rc $? end $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
