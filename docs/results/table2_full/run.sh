#!/bin/bash
# Table II at the `full` budget with the push-rule ablation (`--learner push-rule-ablation`, whose written rule reads
# the goal images), exploration resized to 1,200 episodes per row,
# as one command from simulated passive data on. Writes OUT (default table2_full_out).
set -euo pipefail
OUT=${1:-table2_full_out}
time affordhub experiment table2 --out "$OUT" --budget full \
    --episodes 1200 --episodes-per-round 200 --updates-per-round 300 \
    --learner push-rule-ablation \
    --no-datasets --workers 2 --no-progress
