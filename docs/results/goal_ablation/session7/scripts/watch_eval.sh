#!/bin/bash
# evaluates new prior checkpoints (every 500 steps) of the runs named in $RUNS as they appear
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code9
cd /work/gq/code9
mkdir -p /work/gq/eval
while true; do
  for run in $RUNS; do
    for ck in /work/gq/runs/$run/checkpoints/step-*; do
      s=${ck##*step-}; [[ $s =~ ^[0-9]+$ ]] || continue; step=$((10#$s))
      [ $((step % 500)) -eq 0 ] || continue
      out=/work/gq/eval/${run}_${step}
      [ -f $out/ablation.json ] && continue
      nice -n 10 /work/main/.venv/bin/python benchmarks/goal_ablation.py --scenes 24 --out $out --row "$run $step" $ck/pretrained_model > $out.log 2>&1
    done
  done
  sleep 60
done
