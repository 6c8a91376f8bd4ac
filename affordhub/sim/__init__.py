"""MuJoCo Franka Panda table-top simulator: scene, IK control, tasks, gymnasium envs, experts, passive data.

Importing this package is cheap (no MuJoCo); `affordhub.sim.registration` registers the gymnasium ids.
"""

TASK_NAMES = ("push", "pick_place", "stack")
ENV_IDS = {
    "push": "affordhub/PandaPush-v0",
    "pick_place": "affordhub/PandaPickPlace-v0",
    "stack": "affordhub/PandaStack-v0",
    "explore": "affordhub/PandaExplore-v0",
}


def env_id(task: str) -> str:
    """The gymnasium id of a task's environment, e.g. `env_id("push") -> "affordhub/PandaPush-v0"`."""
    if task not in ENV_IDS:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(ENV_IDS)}")
    return ENV_IDS[task]
