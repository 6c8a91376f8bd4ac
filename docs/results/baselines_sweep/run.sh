#!/usr/bin/env bash
# Sweep of the CVAE and Pix2Pix goal-model baselines, then their goal metrics on the held-out scenes.
#
#   docs/results/baselines_sweep/run.sh [WORK]        (WORK: data and runs, default runs/baselines_sweep)
#
# Every run trains on the same pairs as the affordance prior (each episode's first and last frames, the
# default of `affordhub train cvae|pix2pix`) of one simulated dataset, for the affordance model's budget in
# `affordhub experiment table2 --budget small`: VQ-VAE 500 steps x 16 pairs + prior 100 steps x 32 pairs =
# 11200 pairs, here 700 steps x 16 pairs. Then one `affordhub metrics` call scores them all and writes
# metrics.md / metrics.json next to this script.
set -euo pipefail
HERE="$(dirname "$0")"
WORK="${1:-runs/baselines_sweep}"
DATA="$WORK/data/sim"
mkdir -p "$WORK"
[ -f "$DATA/meta/info.json" ] || affordhub simdata --episodes 240 --exclude-eval-objects --size 64 \
  --image-format png --no-progress "$DATA"

train() {  # NAME KIND [--set FIELD=VALUE ...]
  [ -f "$WORK/$1/model/config.json" ] || affordhub train "$2" --dataset "$DATA" --steps 700 --batch-size 16 \
    --seed 0 --no-progress --out "$WORK/$1" "${@:3}"
  cp "$WORK/$1/summary.json" "$HERE/summary_$1.json"
}
train cvae cvae
train cvae_fb0.5 cvae --set free_bits=0.5
train pix2pix pix2pix
train pix2pix_l1_10 pix2pix --set lambda_l1=10
train pix2pix_l1_1 pix2pix --set lambda_l1=1

affordhub metrics --model "cvae=$WORK/cvae/model" --model "cvae_fb0.5=$WORK/cvae_fb0.5/model" \
  --model "pix2pix=$WORK/pix2pix/model" --model "pix2pix_l1_10=$WORK/pix2pix_l1_10/model" \
  --model "pix2pix_l1_1=$WORK/pix2pix_l1_1/model" --scenes 24 --out "$WORK/metrics"
cp "$WORK/metrics/metrics.md" "$WORK/metrics/metrics.json" "$HERE/"
