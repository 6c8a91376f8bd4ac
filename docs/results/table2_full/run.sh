#!/bin/bash
# Table II at the `full` budget with the measured learner, exploration resized to 1,200 episodes per row,
# as one command from simulated passive data on. Writes OUT (default table2_full_out).
set -euo pipefail
OUT=${1:-table2_full_out}
time affordhub experiment table2 --out "$OUT" --budget full \
    --episodes 1200 --episodes-per-round 200 --updates-per-round 300 \
    --head keypoint_state --action-chunk 4 --random-waypoint-prob 0.5 --waypoint-targets goal --bc-tuples waypoint \
    --no-datasets --workers 2 --no-progress
