#!/bin/bash
# session 8: a demo-sized move recipe on sim400: cell-local VQ-VAE (codebook 1024, 1500 steps, batch 16, last-frame pairs), then the move prior (600 steps, first-last pairs) (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data O=/work/gq/runs/demo8
R=""; [ -d $O/vqvae ] && R="--resume"
[ -f $O/vqvae/summary.json ] || /usr/bin/time -f "vqvae wall %e s" /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true --set codebook_size=1024 --out $O/vqvae --no-progress $R
R=""; [ -d $O/prior ] && R="--resume"
/usr/bin/time -f "prior wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae $O/vqvae --dataset $D/sim400 --preset small --steps 600 --batch-size 32 \
   --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=4 --save-every 150 --eval-every 150 --keep-checkpoints 8 --out $O/prior --no-progress $R
