#!/bin/bash
# session 8: goal ablation rows of the move prior's checkpoints: bash mv_eval.sh RUN STEP [SEED]
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=${CODE:-/work/gq/code13}
cd ${CODE:-/work/gq/code13}
run=$1; step=$2; seed=${3:-0}
ck=/work/gq/runs/$run/checkpoints/step-$(printf %07d $step)/pretrained_model
out=/work/gq/eval8/${run}_${step}_s${seed}${TAG}
mkdir -p /work/gq/eval8
nice -n 5 /work/main/.venv/bin/python benchmarks/goal_ablation.py --scenes 24 --out $out --row "$run $step seed $seed" $ck seed=$seed
