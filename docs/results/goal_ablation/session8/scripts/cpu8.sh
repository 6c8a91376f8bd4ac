#!/bin/bash
# session 8: the new `cpu` recipe end to end on 1200 existing episodes (sim400 + sim800s1), as recipe_commands("cpu") prints it (resumable: rerun)
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code14
cd /work/gq/code14
D=/work/gq/data O=/work/gq/runs/cpu8
while [ ! -f /work/gq/runs/mv9600/summary.json ]; do sleep 20; done
date
R=""; [ -d $O/vqvae ] && R="--resume"
[ -f $O/vqvae/summary.json ] || /usr/bin/time -f "vqvae wall %e s" /work/main/.venv/bin/python -m affordhub.cli train vqvae --dataset $D/sim400 $D/sim800s1 --preset small --steps 1500 --batch-size 16 \
   --last-frame-goal --hflip --set vq_local_codes=true --out $O/vqvae --no-progress $R
date
R=""; [ -d $O/prior ] && R="--resume"
/usr/bin/time -f "prior wall %e s" /work/main/.venv/bin/python -m affordhub.cli train prior --vqvae $O/vqvae --dataset $D/sim400 $D/sim800s1 --preset small --steps 1000 --batch-size 32 \
   --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=4 --save-every 250 --eval-every 250 --keep-checkpoints 8 --out $O/prior --no-progress $R
date
