#!/bin/bash
# Table II at the `small` budget with its default learner (the paper's). Writes OUT (default table2_small_out).
set -euo pipefail
OUT=${1:-table2_small_out}
time affordhub experiment table2 --out "$OUT" --budget small --workers 2 --no-progress
