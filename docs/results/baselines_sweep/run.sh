#!/usr/bin/env bash
# Sweep of the CVAE and Pix2Pix goal-model baselines, then their goal metrics on the held-out scenes.
#
#   docs/results/baselines_sweep/run.sh [WORK]        (WORK: data and runs, default runs/baselines_sweep)
#
# Every run trains on the same pairs as the affordance prior (each episode's first and last frames, the
# default of `affordhub train cvae|pix2pix`) of one simulated dataset, for the affordance model's budget in
# `affordhub experiment table2 --budget small`: VQ-VAE 500 steps x 16 pairs + prior 100 steps x 32 pairs =
# 11200 pairs, here 700 steps x 16 pairs. The runs go in parallel (JOBS at once, default 4); then one
# `affordhub metrics` call scores them all and writes metrics.md / metrics.json next to this script.
set -euo pipefail
HERE="$(cd "$(dirname "$0")" && pwd)"
WORK="${1:-runs/baselines_sweep}"
AFFORDHUB="${AFFORDHUB:-affordhub}"
JOBS="${JOBS:-4}"
STEPS=700
BATCH=16
DATA="$WORK/data/sim"

if [ ! -f "$DATA/meta/info.json" ]; then
  $AFFORDHUB simdata --episodes 240 --exclude-eval-objects --size 64 --image-format png --no-progress "$DATA"
fi

# name kind settings...
RUNS=(
  "cvae cvae"
  "cvae_fb0.5 cvae --set free_bits=0.5"
  "pix2pix pix2pix"
  "pix2pix_l1_10 pix2pix --set lambda_l1=10"
  "pix2pix_l1_1 pix2pix --set lambda_l1=1"
)

train() {
  local name=$1 kind=$2
  shift 2
  if [ ! -f "$WORK/$name/model/config.json" ]; then
    $AFFORDHUB train "$kind" --dataset "$DATA" --steps $STEPS --batch-size $BATCH --seed 0 --no-progress \
      --out "$WORK/$name" "$@" > "$WORK/$name.log" 2>&1
  fi
}

mkdir -p "$WORK"
for run in "${RUNS[@]}"; do
  while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do sleep 5; done
  # shellcheck disable=SC2086
  train $run &
done
wait

MODELS=()
for run in "${RUNS[@]}"; do
  name=${run%% *}
  MODELS+=(--model "$name=$WORK/$name/model")
done
$AFFORDHUB metrics "${MODELS[@]}" --scenes 24 --out "$WORK/metrics"
cp "$WORK/metrics/metrics.md" "$WORK/metrics/metrics.json" "$HERE/"
for run in "${RUNS[@]}"; do
  name=${run%% *}
  cp "$WORK/$name/summary.json" "$HERE/summary_$name.json"
done
