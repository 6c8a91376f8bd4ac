#!/bin/bash
# in-distribution reference: session-6 priors (loadable by current code) on scenes with objects training shows
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl PYTHONPATH=/work/main
cd /work/main
R=/work/gq/runs
/usr/bin/time -f "%e s wall" nice -n 10 .venv/bin/python benchmarks/goal_ablation.py --scenes 24 --scene-objects seen --out /work/gq/eval7/seen \
  --row "cell-local 3600 start-0.5 no plan 1000 steps" $R/pc3600_start/checkpoints/step-0001000/pretrained_model \
  --row "cell-local 3600 first-last channel-shuffle pointer plan 6 1000 steps" $R/fl_ptr6_cs/checkpoints/step-0001000/pretrained_model \
  --row "the same sampled with prior_plan_keeps_rest" /work/gq/ck/fl_ptr6_cs_1000_keep
# second call: the base (not cell-local) encoder, 1200 episodes
/usr/bin/time -f "%e s wall" nice -n 10 .venv/bin/python benchmarks/goal_ablation.py --scenes 24 --scene-objects seen --out /work/gq/eval7/seen_base \
  --row "base encoder 1200 start-0.5 no plan 500 steps" $R/p_start/checkpoints/step-0000500/pretrained_model
