#!/bin/bash
# The goal-metrics table: the `demo` recipe's data and VQ-VAE, the move prior with a plain offset head and with the
# destination pointer (one landing cell, or the object's whole footprint: the recipe's), the random-translation
# control, scored by `affordhub metrics`
# on the 24 held-out scenes against their real pairs. Public CLI only.
#   docs/results/goal_metrics/run.sh [OUT]      (default OUT: runs/goal_metrics)
# VQ_STEPS (default 1500, the recipe's) and PRIOR_STEPS (default 100, the recipe's) resize the two training stages;
# VQVAE=FOLDER trains the priors on that VQ-VAE (e.g. one of the VQ-VAE run's checkpoints/step-*/pretrained_model).
set -euo pipefail
OUT=${1:-runs/goal_metrics}
VQ_STEPS=${VQ_STEPS:-1500}
PRIOR_STEPS=${PRIOR_STEPS:-100}
mkdir -p "$OUT"
SECONDS=0
[ -f "$OUT/data/sim/meta/info.json" ] || affordhub simdata "$OUT/data/sim" --episodes 400 --workers 2 \
  --exclude-eval-objects --image-format png --no-progress
[ -f "$OUT/vqvae/policy/model.safetensors" ] || affordhub train vqvae --dataset "$OUT/data/sim" --preset small \
  --steps "$VQ_STEPS" --batch-size 16 --last-frame-goal --hflip --set vq_local_codes=true --set codebook_size=1024 \
  --set vq_num_downsamples=2 --no-progress --out "$OUT/vqvae"
VQVAE=${VQVAE:-$OUT/vqvae}
for variant in plain pointer footprint; do
  extra=""
  [ "$variant" = pointer ] && extra="--set prior_move_pointer=true"
  [ "$variant" = footprint ] && extra="--set prior_move_pointer=true --set prior_move_footprint=true"
  [ -f "$OUT/priors/$variant/policy/model.safetensors" ] || affordhub train prior --vqvae "$VQVAE" \
    --dataset "$OUT/data/sim" --preset small --steps "$PRIOR_STEPS" --batch-size 32 --start-goal 0 --hflip \
    --set prior_plan_cells=6 --set prior_move_radius=8 $extra --seed 0 --no-progress --out "$OUT/priors/$variant"
done
affordhub metrics --model "plain offset head=$OUT/priors/plain/policy" \
  --model "destination pointer=$OUT/priors/pointer/policy" \
  --model "footprint pointer=$OUT/priors/footprint/policy" \
  --model "random translation=written:random-translation" --scenes 24 --samples 8 --seed 0 --out "$OUT/metrics"
echo "goal metrics: ${SECONDS}s -> $OUT/metrics/metrics.md"
