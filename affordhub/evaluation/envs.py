"""How the evaluator builds task environments and experts.

The runner never imports `affordhub.sim` directly: it goes through an `EnvSuite`, a small picklable
object that worker processes rebuild environments from. `PandaSuite` is the real MuJoCo Panda
benchmark; tests substitute a cheap suite with the same contract.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

from affordhub.sim.registry import TASK_NAMES, task_info


class EnvSuite(Protocol):
    """What the runner needs from a family of goal-conditioned task environments."""

    def task_names(self) -> tuple[str, ...]:
        """Names of the tasks this suite can build (e.g. `("push", "pick_place", "stack")`)."""

    def make_env(self, task: str, goal_index: int | None, image_size: int, action_mode: str = "delta") -> Any:
        """A gymnasium env for `task` at test goal `goal_index` (None: randomized goal), `render_mode="rgb_array"`,
        taking actions in `action_mode` (the Panda envs: "delta" or "position").

        The env ends every episode by itself: terminated, or truncated by a `TimeLimit`.
        """

    def make_expert(self, env: Any) -> Any:
        """A scripted expert on privileged state for `env`: `expert.reset()`, `expert.act() -> action`."""


# Table II's episode length in position mode (absolute end-effector targets, the explored policies' mode; the
# scripted expert needs 5-16 such steps). Every front end builds its envs here (`affordhub eval`, `experiment table2`,
# the demo, `lerobot-eval`), so all of them score an explored policy on the same episodes. Delta mode keeps each
# task's own length (push 75, pick_place 100, stack 150).
POSITION_EPISODE_STEPS = 25


@dataclass(frozen=True)
class PandaSuite:
    """The MuJoCo Franka Panda tasks registered by `affordhub.sim` (`affordhub/Panda*-v0`); position-mode episodes
    last `POSITION_EPISODE_STEPS` steps."""

    def task_names(self) -> tuple[str, ...]:
        return TASK_NAMES

    def make_env(self, task: str, goal_index: int | None, image_size: int, action_mode: str = "delta"):
        import gymnasium as gym

        import affordhub.sim.registration  # noqa: F401  (registers the gymnasium ids)

        return gym.make(
            task_info(task).env_id,
            goal_index=goal_index,
            image_size=image_size,
            render_mode="rgb_array",
            action_mode=action_mode,
            max_episode_steps=POSITION_EPISODE_STEPS if action_mode == "position" else None,
        )

    def make_expert(self, env):
        from affordhub.sim.experts import make_expert

        return make_expert(env)
