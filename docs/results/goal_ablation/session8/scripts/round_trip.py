"""Session 8: the VQ-VAE round trip of the goal ablation's held-out scenes, read back like goals.

    SCENES=24 SCENE_SEED=1000 python round_trip.py VQ_DIR OUT.json
"""

import json
import os
import sys

import torch

from affordhub.metrics import make_scenes
from affordhub.metrics.evaluate import evaluate_goals, reconstruct_scenes
from affordhub.policies.affordance.modeling_affordance import AffordancePolicy

torch.set_num_threads(1)
policy = AffordancePolicy.from_pretrained(sys.argv[1]).eval()
scenes = make_scenes(int(os.environ.get("SCENES", 24)), seed=int(os.environ.get("SCENE_SEED", 1000)))
row, _ = evaluate_goals(scenes, reconstruct_scenes(policy, scenes))
json.dump({"vqvae": sys.argv[1], "scenes": len(scenes), "scene_seed": int(os.environ.get("SCENE_SEED", 1000)),
           "round_trip": row}, open(sys.argv[2], "w"), indent=1)
print(round(row["objects_present"] * 100), round(row["goals_inventing"] * 100))
