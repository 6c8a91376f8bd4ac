#!/bin/bash
# Session 25: the measured table's learner at 800 episodes (session 24's one-command size) with every chunk, or
# three in four, the exploration rule's (random-waypoint probability 1.0 / 0.75 instead of 0.5); ours and oracle
# goals, 3 seeds, on session 24's goal models; same evaluation trials as session 24's table.
G=/work/s24/table2_measured/runs
cd /work/wt/s25
for P in "$@"; do
  echo "start p=$P $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
  ( time PYTHONPATH=/work/wt/s25 .venv/bin/affordhub experiment table2 --out /work/s25/rwp$P --budget full \
      --episodes 800 --episodes-per-round 200 --updates-per-round 300 \
      --model $G/prior/policy --cvae $G/cvae/model --pix2pix $G/pix2pix/model --methods ${METHODS:-ours,oracle} \
      --head keypoint_state --action-chunk 4 --random-waypoint-prob $P --waypoint-targets goal --bc-tuples waypoint \
      --workers 2 --no-progress ) 2>&1
  echo "rc $? p=$P end $(date -u +%FT%TZ)"
done
