#!/bin/bash
# Goal quality of the demo's prior and of the same prior with the destination pointer, on the 24 held-out scenes
# of scene seed 1000 and the 48 of scene seed 2000, sampling seeds 0-2, 8 goals per scene. Writes OUT.
set -euo pipefail
OUT=${1:-goal_metrics_out}
mkdir -p "$OUT"
affordhub demo --out "$OUT/demo" --workers 1
affordhub train prior --vqvae "$OUT/demo/runs/vqvae" --dataset "$OUT/demo/data/sim" --preset small \
    --steps 100 --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 \
    --set prior_move_pointer=true --seed 0 --no-progress --out "$OUT/pointer_prior"
for scene_seed in 1000 2000; do
    scenes=24
    if [ "$scene_seed" = 2000 ]; then scenes=48; fi
    for seed in 0 1 2; do
        affordhub metrics --scenes "$scenes" --scene-seed "$scene_seed" --seed "$seed" \
            --model "demo prior=$OUT/demo/runs/prior/policy" \
            --model "with the destination pointer=$OUT/pointer_prior/policy" \
            --out "$OUT/scenes${scene_seed}_seed$seed"
    done
done
