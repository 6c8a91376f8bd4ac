"""Session 7: what an explored policy does on the test goals: per task, over TRIALS trials per goal, how often the
hand went below 6 cm, how often an object moved > 2 cm, was lifted > 3 cm, and the moved cube's final distance to
its goal (position mode, 25 steps, as Table II's evaluation).

    python closed_loop.py POLICY_DIR [TRIALS]     -> prints JSON
"""

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

import affordhub.sim.registration  # noqa: F401
from affordhub.evaluation.policies import PretrainedPolicy
from affordhub.sim import TASK_NAMES, env_id

torch.set_num_threads(1)


def main(policy_dir: str, trials: int = 5) -> None:
    policy = PretrainedPolicy(Path(policy_dir))
    summary = {}
    for task in TASK_NAMES:
        rows = []
        for goal in (0, 1):
            env = gym.make(env_id(task), goal_index=goal, image_size=64, action_mode="position", max_episode_steps=25)
            for trial in range(trials):
                obs, _ = env.reset(seed=1000 + trial)
                policy.reset(env, trial)
                sim = env.unwrapped.sim
                start = sim.object_positions().copy()
                lowest, moved, lifted = 1.0, 0.0, 0.0
                for _ in range(25):
                    obs, _, terminated, truncated, _ = env.step(np.clip(policy.act(obs, ""), -1, 1))
                    now = sim.object_positions()
                    lowest = min(lowest, float(obs["agent_pos"][2]))
                    moved = max(moved, float(np.linalg.norm(now - start, axis=1).max()))
                    lifted = max(lifted, float((now[:, 2] - start[:, 2]).max()))
                    if terminated or truncated:
                        break
                target = env.unwrapped.episode.goal_positions[0]
                rows.append((lowest < 0.06, moved > 0.02, lifted > 0.03, float(np.linalg.norm(now[0] - target))))
            env.close()
        table = np.array(rows, float)
        summary[task] = {
            "trials": len(rows),
            "hand_below_6cm": float(table[:, 0].mean()),
            "object_moved": float(table[:, 1].mean()),
            "object_lifted": float(table[:, 2].mean()),
            "first_object_final_distance_to_goal_cm": 100 * float(table[:, 3].mean()),
        }
    print(json.dumps({"policy": policy_dir, **summary}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1], *(int(a) for a in sys.argv[2:]))
