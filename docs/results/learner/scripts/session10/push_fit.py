"""Session 10: how well a run's trained policy fits its own buffer's chunks: the mean absolute error (action units,
per waypoint, x y z) of the planned chunk against the executed one at every chunk start of every third episode,
for the goal-push chunks (recognised by their heights and closed gripper) and for the others. The goal is the
episode's final frame (the `final` relabelling).

    python push_fit.py RUN [POLICY_DIR]      -> prints JSON
"""

import json
import sys
from pathlib import Path

import numpy as np
import torch

from affordhub.exploration.buffer import EpisodeRecord
from affordhub.policies.affordance import AffordancePolicy
from affordhub.sim.experts import PUSH_HEIGHT, SAFE_HEIGHT
from affordhub.sim.scene import position_target
from affordhub.utils.images import to_float

torch.set_num_threads(1)


def main(run: str, policy_dir: str = "") -> None:
    policy = AffordancePolicy.from_pretrained(policy_dir or str(Path(run) / "policy"))
    policy.eval()
    errors = {"goal_push": [], "other": []}
    for path in sorted((Path(run) / "episodes").glob("*.npz"))[::3]:
        episode = EpisodeRecord.load(path)
        goal = to_float(episode.frames[-1][None])
        for t in range(0, len(episode.actions) - 3, 4):
            executed = episode.actions[t : t + 4]
            heights = position_target(executed[:, :3])[:, 2]
            push = (
                abs(heights[0] - SAFE_HEIGHT) < 1e-4
                and np.allclose(heights[1:], PUSH_HEIGHT, atol=1e-4)
                and (executed[:, 3] == 1).all()
            )
            image, state = to_float(episode.frames[t][None]), torch.from_numpy(episode.states[t][None])
            with torch.no_grad():
                planned = policy._action_chunk(policy.encode(image), policy.encode(goal), image, goal, state)[0]
            errors["goal_push" if push else "other"].append(np.abs(planned.numpy() - executed)[:, :3].mean(1))
    result = {"run": run, "policy": policy_dir or str(Path(run) / "policy")}
    for kind, values in errors.items():
        values = np.array(values)
        result[kind] = {"chunks": len(values), "mean_abs_error_per_waypoint": values.mean(0).round(4).tolist()}
    print(json.dumps(result))


if __name__ == "__main__":
    main(*sys.argv[1:])
