"""Session 8: what a policy does to the task's own cube (objects[0]) on the test goals, TRIALS trials per goal
(position mode, 25 steps, the trial seeds of session 7's closed_loop.py): how often the hand went below 6 cm, the
task's cube moved > 2 cm, another object did, and how far the cube ended from its goal against where it started.

    python task_cube.py POLICY_DIR... [--trials N]     -> prints JSON {policy: {task: ...}}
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


def task_cube(policy_dir: str, trials: int) -> dict:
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
                target = env.unwrapped.episode.goal_positions[0]
                lowest, cube_moved, other_moved = 1.0, 0.0, 0.0
                for _ in range(25):
                    obs, _, terminated, truncated, _ = env.step(np.clip(policy.act(obs, ""), -1, 1))
                    moved = np.linalg.norm(sim.object_positions() - start, axis=1)
                    lowest = min(lowest, float(obs["agent_pos"][2]))
                    cube_moved, other_moved = max(cube_moved, moved[0]), max(other_moved, moved[1:].max(initial=0.0))
                    if terminated or truncated:
                        break
                end = sim.object_positions()[0]
                rows.append((lowest < 0.06, cube_moved > 0.02, other_moved > 0.02,
                             np.linalg.norm(start[0] - target), np.linalg.norm(end - target)))  # fmt: skip
            env.close()
        table = np.array(rows, float)
        summary[task] = {
            "trials": len(rows),
            "hand_below_6cm": float(table[:, 0].mean()),
            "task_cube_moved": float(table[:, 1].mean()),
            "other_object_moved": float(table[:, 2].mean()),
            "cube_to_goal_start_cm": 100 * float(table[:, 3].mean()),
            "cube_to_goal_end_cm": 100 * float(table[:, 4].mean()),
            "cube_ended_closer_by_2cm": float((table[:, 4] < table[:, 3] - 0.02).mean()),
        }
    return summary


def main(args: list[str]) -> None:
    trials = int(args[args.index("--trials") + 1]) if "--trials" in args else 5
    policies = [a for i, a in enumerate(args) if a != "--trials" and (i == 0 or args[i - 1] != "--trials")]
    print(json.dumps({p: task_cube(p, trials) for p in policies}, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
