#!/bin/bash
# session 9: goal-ablation rows: bash eval9.sh NAME POLICY_DIR SCENE_SEED SEED...
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=${CODE:-/work/gq/code15}
cd ${CODE:-/work/gq/code15}
name=$1 policy=$2 scene_seed=$3; shift 3
scenes=24; [ "$scene_seed" = 2000 ] && scenes=48
for seed in "$@"; do
  out=/work/gq/eval9/${name}${TAG}_scenes${scene_seed}_s${seed}
  [ -f $out/ablation.json ] && continue
  /usr/bin/time -f "eval wall %e s" nice -n 5 /work/main/.venv/bin/python benchmarks/goal_ablation.py --scenes $scenes --scene-seed $scene_seed --out $out --row "$name$TAG seed $seed" $policy seed=$seed
done
