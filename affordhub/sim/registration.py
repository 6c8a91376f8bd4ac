"""Registers the affordhub Panda environments with gymnasium (string entry point: MuJoCo loads on first make).

Each id gets its task's `max_episode_steps`, so `gym.make` wraps the env in gymnasium's `TimeLimit`, and
`gym.make(id, max_episode_steps=K)` sets another episode length.
"""

import gymnasium as gym

from affordhub.sim.registry import EXPLORE, TASKS

for _info in (*TASKS.values(), EXPLORE):
    if _info.env_id not in gym.registry:
        gym.register(
            id=_info.env_id,
            entry_point="affordhub.sim.envs:PandaEnv",
            max_episode_steps=_info.max_episode_steps,
            kwargs={"task": None if _info.entry_point is None else _info.name},
        )
