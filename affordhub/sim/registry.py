"""The task registry: everything the rest of affordhub knows about a task, in one row per task.

A row names the task, says how reports and lerobot-eval show it, which gymnasium id runs it and for how many
steps, and where its `Task` class is (`module:Class`, loaded on first use as gymnasium loads entry points).
The `Task` class holds the behaviour: default objects, test goals, the success predicate, the scripted expert
for an evaluation episode, and the scripted interaction simulated data shows (`affordhub.sim.tasks`).

Listing tasks (the CLI's defaults, report columns, gymnasium registration) reads only this module, which
imports nothing heavy. Adding a task: one `Task` subclass in `affordhub/sim/tasks.py` and one row here. `affordhub.sim.tasks` does
not import this module: the dependency goes one way, registry -> tasks, through the entry point.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass


@dataclass(frozen=True)
class TaskInfo:
    """One registered task (or the task-free exploration scene, whose `entry_point` is None)."""

    name: str
    title: str  # column title in results tables (the paper's Table II)
    description: str  # the instruction lerobot-eval shows as the env's `task_description`
    env_id: str  # gymnasium id, registered by `affordhub.sim.registration`
    max_episode_steps: int  # gymnasium's TimeLimit
    entry_point: str | None  # "module:Class" of the `Task` subclass

    def task_class(self) -> type:
        """The `Task` subclass of this row (imports MuJoCo the first time)."""
        if self.entry_point is None:
            raise ValueError(f"{self.name!r} has no task: it is the exploration scene")
        module, _, attribute = self.entry_point.partition(":")
        return getattr(importlib.import_module(module), attribute)


TASKS: dict[str, TaskInfo] = {
    info.name: info
    for info in (
        TaskInfo(
            "push",
            "Pushing",
            "push the object to where it is in the goal image",
            "affordhub/PandaPush-v0",
            75,
            "affordhub.sim.tasks:PushTask",
        ),
        TaskInfo(
            "pick_place",
            "Pick and Place",
            "pick up the object and place it where it is in the goal image",
            "affordhub/PandaPickPlace-v0",
            100,
            "affordhub.sim.tasks:PickPlaceTask",
        ),
        TaskInfo(
            "stack",
            "Stacking",
            "stack the objects as in the goal image",
            "affordhub/PandaStack-v0",
            150,
            "affordhub.sim.tasks:StackTask",
        ),
    )
}
EXPLORE = TaskInfo("explore", "Exploration", "interact with the objects", "affordhub/PandaExplore-v0", 100, None)
TASK_NAMES: tuple[str, ...] = tuple(TASKS)


def task_info(name: str) -> TaskInfo:
    """The registry row of `name`; ValueError naming the known tasks otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of {', '.join(TASKS)}")
    return TASKS[name]


def make_task(name: str):
    """A `Task` instance of the registered task `name` (imports `affordhub.sim.tasks`, and so MuJoCo)."""
    return task_info(name).task_class()()
