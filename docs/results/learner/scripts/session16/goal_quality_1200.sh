#!/bin/bash
# Session 16: goal quality of session 15's pointer prior (400 episodes, 100 steps) against the pointer prior on 1,200
# episodes (pointer_prior_1200.sh), session 9's protocol as session 15's goal_quality.sh (the 24 held-out scenes of
# scene seed 1000 and the 48 of 2000; sampling seeds 0-2, 8 goals per scene), then session 15's goal_kinds.py on the
# 240 exploration scenes of `explore --seed 0`. Writes /work/s16/goal_quality/.
export OMP_NUM_THREADS=1 PYTHONPATH=${CODE:-/work/wt/s16}
cd ${CODE:-/work/wt/s16}
PY=/work/main/.venv/bin/python; NEW=/work/s16/priors/pointer1200/policy
for scene_seed in 1000 2000; do
  scenes=24; [ $scene_seed = 2000 ] && scenes=48
  for seed in 0 1 2; do
    out=/work/s16/goal_quality/scenes${scene_seed}_s$seed
    [ -f $out/ablation.json ] && continue
    $PY benchmarks/goal_ablation.py --scenes $scenes --scene-seed $scene_seed --out $out \
      --row "pointer, 400 episodes" /work/s12/priors/pointer_policy seed=$seed \
      --row "pointer, 1200 episodes" $NEW seed=$seed
  done
done
mkdir -p /work/s16/goal_quality/goal_kinds
$PY docs/results/learner/scripts/session15/goal_kinds.py $NEW 240 0 /work/s16/goal_quality/goal_kinds/pointer1200.json
