#!/bin/bash
# Session 15: goal quality of the demo's prior and of the same prior with the destination pointer, session 9's
# protocol (benchmarks/goal_ablation.py; the 24 held-out scenes of scene seed 1000 and the 48 of 2000; sampling seeds
# 0-2, 8 goals per scene). Writes /work/s15/goal_quality/scenes<SCENE_SEED>_s<SEED>/.
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/s15/code15b}
cd ${CODE:-/work/s15/code15b}
for scene_seed in 1000 2000; do
  scenes=24; [ $scene_seed = 2000 ] && scenes=48
  for seed in 0 1 2; do
    out=/work/s15/goal_quality/scenes${scene_seed}_s$seed
    [ -f $out/ablation.json ] && continue
    /work/main/.venv/bin/python benchmarks/goal_ablation.py --scenes $scenes --scene-seed $scene_seed --out $out \
      --row "demo prior" /work/s12/demo/runs/prior/policy seed=$seed \
      --row "with the destination pointer" /work/s12/priors/pointer_policy seed=$seed
  done
done
