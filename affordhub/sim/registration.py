"""Registers the affordhub Panda environments with gymnasium (string entry point: MuJoCo loads on first make)."""

import gymnasium as gym

from affordhub.sim import ENV_IDS

for _task, _env_id in ENV_IDS.items():
    if _env_id not in gym.registry:
        gym.register(
            id=_env_id,
            entry_point="affordhub.sim.envs:PandaEnv",
            kwargs={"task": None if _task == "explore" else _task},
        )
