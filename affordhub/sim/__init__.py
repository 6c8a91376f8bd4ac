"""MuJoCo Franka Panda table-top simulator: scene, IK control, tasks, gymnasium envs, experts, passive data.

Importing this package registers the gymnasium ids (`affordhub.sim.registration`) and is cheap otherwise (no
MuJoCo: the env modules load on the first `gym.make`). The tasks are listed in `affordhub.sim.registry`.
"""

import affordhub.sim.registration  # noqa: F401  (gymnasium ids affordhub/Panda*-v0)
from affordhub.sim.registry import EXPLORE, TASK_NAMES, TASKS

__all__ = ["ACTION_MODES", "ENV_IDS", "EXPLORE", "TASKS", "TASK_NAMES", "env_id"]

ENV_IDS = {name: info.env_id for name, info in (*TASKS.items(), (EXPLORE.name, EXPLORE))}
ACTION_MODES = ("delta", "position")  # the Panda envs' action modes (docs/sim.md); "delta" is the default


def env_id(task: str) -> str:
    """The gymnasium id of a task's environment, e.g. `env_id("push") -> "affordhub/PandaPush-v0"`."""
    if task not in ENV_IDS:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(ENV_IDS)}")
    return ENV_IDS[task]
