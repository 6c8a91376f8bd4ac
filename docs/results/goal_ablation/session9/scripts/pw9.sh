#!/bin/bash
# session 9: prior width/depth ablation on the demo's VQ-VAE (demo9), its 400 simulated episodes, the small recipe's prior settings, 100 steps: bash pw9.sh NAME [--set FIELD=VALUE ...]
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code18
cd /work/gq/code18
name=$1; shift
O=/work/gq/runs/pw9_$name
[ -f $O/summary.json ] || /usr/bin/time -f "prior $name wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae /work/gq/runs/demo9/runs/vqvae --dataset /work/gq/runs/demo9/data/sim --preset small --steps 100 --batch-size 32 \
   --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 "$@" --out $O --no-progress
CODE=/work/gq/code18 bash /work/gq/eval9.sh pw9_$name $O/policy 1000 0
CODE=/work/gq/code18 bash /work/gq/eval9.sh pw9_$name $O/policy 2000 0
