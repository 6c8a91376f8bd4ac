"""The evaluation scenes: the first observation of every test goal of every task (goal grids, the study's scenes)."""

from __future__ import annotations


def evaluation_scenes(seed: int, image_size: int = 64):
    """The first observation of every test goal of every task: (names, images float (N, 3, S, S) in [0, 1])."""
    import gymnasium as gym
    import torch

    import affordhub.sim.registration  # noqa: F401  (registers the environments)
    from affordhub.sim import TASK_NAMES, env_id
    from affordhub.utils.images import to_float

    names, images = [], []
    for task in TASK_NAMES:
        env = gym.make(env_id(task), goal_index=0, image_size=image_size)
        for goal_index in range(env.unwrapped.task.num_test_goals):
            env.close()
            env = gym.make(env_id(task), goal_index=goal_index, image_size=image_size)
            obs, _ = env.reset(seed=seed)
            names.append(f"{task} goal {goal_index}")
            images.append(to_float(obs["pixels"]))
        env.close()
    return names, torch.stack(images)
