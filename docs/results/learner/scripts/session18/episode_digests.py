"""Session 18: digests of exploration episodes, to compare two versions of the library byte for byte.

    MUJOCO_GL=egl PYTHONPATH=LIBRARY python docs/results/learner/scripts/session18/episode_digests.py MODEL OUT.json

Run once with PYTHONPATH at the code before a change and once after, then `cmp` the two files. Covers the measured
table's learner with `goal` and `goal_pick` (8 episodes each), the paper's head with ours, the keypoint head with
oracle goals, keypoint_state with no goals and the paper's head with curiosity (6 each); the untrained heads start
from torch seed 0. Per episode: frames, codes, actions, object positions, goal image and codes, metadata.
"""

import hashlib
import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
import numpy as np
import torch

import affordhub
from affordhub.exploration.rollout import ExploreConfig, RolloutContext

torch.set_num_threads(1)
model = sys.argv[1]
table = dict(head="keypoint_state", action_chunk=4, random_waypoint_prob=0.5)
runs = {
    "table_goal": (8, dict(method="ours", goal_model=model, waypoint_targets="goal", **table)),
    "table_goal_pick": (8, dict(method="ours", goal_model=model, waypoint_targets="goal_pick", **table)),
    "mlp_ours": (6, dict(method="ours", goal_model=model)),
    "keypoint_oracle": (6, dict(method="oracle", head="keypoint")),
    "keypoint_state_none": (6, dict(method="none", head="keypoint_state", action_chunk=4)),
    "mlp_curiosity": (6, dict(method="curiosity")),
}
fields = ("frames", "codes", "actions", "object_positions", "goal_image", "goal_codes")
digests = {}
for name, (episodes, options) in runs.items():
    config = ExploreConfig(
        encoder=model, episodes=episodes, episodes_per_round=episodes // 2, episode_steps=15, **options
    )
    torch.manual_seed(0)
    context = RolloutContext(config)
    for index in range(episodes):
        record = context.run(index)
        digest = {k: hashlib.sha256(np.ascontiguousarray(getattr(record, k)).tobytes()).hexdigest() for k in fields}
        digest["metadata"] = hashlib.sha256(json.dumps(record.metadata, sort_keys=True).encode()).hexdigest()
        digests[f"{name}/{index}"] = digest
with open(sys.argv[2], "w") as out:
    json.dump(digests, out, indent=1)
print(f"{len(digests)} episodes, library {os.path.dirname(affordhub.__file__)}")
