#!/bin/bash
# session 9: the `cpu` recipe at 16x16 (recipe_commands("cpu")) end to end on fresh data, each stage timed; resumable: rerun
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/gq/code15
cd /work/gq/code15
A="/work/main/.venv/bin/python -m affordhub.cli"
D=/work/gq/data/cpu9 O=/work/gq/runs/cpu9
SR=""; [ -d $D ] && SR="--resume"
[ -f $O/simdata.done ] || /usr/bin/time -f "simdata wall %e s" $A simdata $D --episodes 1200 --workers 2 --exclude-eval-objects --image-format png --no-progress $SR && mkdir -p $O && touch $O/simdata.done
R=""; [ -d $O/vqvae ] && R="--resume"
[ -f $O/vqvae/summary.json ] || /usr/bin/time -f "vqvae wall %e s" $A train vqvae --dataset $D --preset small --steps 1500 --batch-size 16 --last-frame-goal --hflip --set vq_local_codes=true --set codebook_size=1024 --set vq_num_downsamples=2 --out $O/vqvae --no-progress $R
R=""; [ -d $O/prior ] && R="--resume"
/usr/bin/time -f "prior wall %e s" $A train prior --vqvae $O/vqvae --dataset $D --preset small --steps 400 --batch-size 32 --start-goal 0 --hflip --set prior_plan_cells=6 --set prior_move_radius=8 --out $O/prior --no-progress $R
