"""Session 18: where an exploration step's time goes, `cProfile` of `RolloutContext.run` in one process.

    MUJOCO_GL=egl PYTHONPATH=. python docs/results/learner/scripts/session18/profile_step.py MODEL paper|table [cumulative|tottime]

24 episodes of 15 actions (after one warm-up episode), goals and encoder from MODEL (the session: the demo's prior);
`table` is the measured Table II's learner (keypoint_state head, chunks of 4, waypoint chunks toward the goal).
"""

import cProfile
import os
import pstats
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
import torch

from affordhub.exploration.rollout import ExploreConfig, RolloutContext

torch.set_num_threads(1)
model, learner = sys.argv[1], sys.argv[2]
table = dict(head="keypoint_state", action_chunk=4, random_waypoint_prob=0.5, waypoint_targets="goal")
config = ExploreConfig(
    method="ours",
    encoder=model,
    goal_model=model,
    episodes=60,
    episodes_per_round=12,
    episode_steps=15,
    **(table if learner == "table" else {}),
)
context = RolloutContext(config)
context.run(0)
profile = cProfile.Profile()
started = time.perf_counter()
profile.enable()
for index in range(12, 36):
    context.run(index)
profile.disable()
print(f"{(time.perf_counter() - started) / (24 * 15) * 1e3:.1f} ms per step under the profiler")
pstats.Stats(profile).sort_stats(sys.argv[3] if len(sys.argv) > 3 else "cumulative").print_stats(40)
