#!/bin/bash
# regenerate session 5's 1200 held-out-object episodes and the base VQ-VAE (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code6
cd /work/gq/code6
PY=/work/main/.venv/bin/python
D=/work/gq/data
set -e
[ -f $D/sim400/meta/info.json ] || $PY -m affordhub.cli simdata $D/sim400 --episodes 400 --seed 0 --workers 1 --image-format png --exclude-eval-objects --no-progress
[ -f $D/sim800s1/meta/info.json ] || $PY -m affordhub.cli simdata $D/sim800s1 --episodes 800 --seed 1 --workers 1 --image-format png --exclude-eval-objects --no-progress
R=""; [ -d /work/gq/runs/vq_base ] && R="--resume"
[ -f /work/gq/runs/vq_base/summary.json ] || $PY -m affordhub.cli train vqvae --dataset $D/sim400 --preset small --steps 1500 --batch-size 16 --last-frame-goal --hflip --out /work/gq/runs/vq_base --no-progress $R
echo BASE DONE
