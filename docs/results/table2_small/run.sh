#!/bin/bash
# Table II at the `small` budget with the paper's learner (`--learner paper`). Writes OUT (default table2_small_out).
set -euo pipefail
OUT=${1:-table2_small_out}
time affordhub experiment table2 --out "$OUT" --budget small --learner paper --workers 2 --no-progress
