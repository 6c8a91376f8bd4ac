"""The Panda tasks as a `lerobot-eval` environment: `--env.type=affordhub`.

    lerobot-eval --env.type=affordhub \\
        --env.task=push,pick_place,stack --policy.path=<ckpt>/pretrained_model --policy.device=cpu \\
        --eval.n_episodes=10 --eval.batch_size=1 --output_dir=outputs/eval/aff

Installing affordhub (`make install`) also installs the plugin shims `lerobot_env_affordhub` and
`lerobot_policy_affordance`, which lerobot's CLIs import by name at start-up, so `affordhub` is a known env
type and `affordance` a known policy type; `--env.discover_packages_path=affordhub.evaluation` still works. Each (task, test goal) becomes
one lerobot "task" (`task_group` = task name, `task_id` = goal index, -1 with `random_goals`), so
`eval_info.json` reports each test goal and each task, like `affordhub eval`. The episode seeds are lerobot's
(`--seed` + episode index), not `affordhub eval`'s, so the two tools' numbers are comparable, not identical.

Observation mapping (`lerobot.envs.utils.preprocess_observation` plus `GoalImageToPolicyFormat`):
`pixels` -> `observation.image`, `agent_pos` -> `observation.state`, `goal_image` -> `observation.goal_image`
(float32 (B, 3, H, W) in [0, 1], exactly as `affordhub eval` feeds a policy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.processor import PolicyProcessorPipeline
from lerobot.processor.pipeline import ObservationProcessorStep, ProcessorStepRegistry

import affordhub.policies.affordance  # noqa: F401  (so --env.discover_packages_path also makes `affordance` known)
from affordhub.evaluation.envs import PandaSuite
from affordhub.keys import ACTION, OBS_GOAL_IMAGE, OBS_IMAGE, OBS_STATE
from affordhub.sim.registry import TASK_NAMES, task_info
from affordhub.utils.images import to_float


@dataclass
@ProcessorStepRegistry.register(name="affordhub_goal_image_to_policy_format")
class GoalImageToPolicyFormat(ObservationProcessorStep):
    """`observation.goal_image` as lerobot-eval leaves it (float (B, H, W, 3) in 0..255) -> (B, 3, H, W) in [0, 1]."""

    def observation(self, observation):
        goal = observation.get(OBS_GOAL_IMAGE)
        if goal is not None and goal.ndim == 4 and goal.shape[-1] == 3:
            observation = dict(observation)
            observation[OBS_GOAL_IMAGE] = to_float(goal)
        return observation

    def transform_features(self, features):
        return features


class TaskDescription(gym.Wrapper):
    """Adds the `task_description` string lerobot-eval asks every env for (an async worker dies without it)."""

    def __init__(self, env: gym.Env, description: str):
        super().__init__(env)
        self.task_description = description


def make_task_env(task: str, goal_index: int | None, image_size: int, action_mode: str = "delta") -> gym.Env:
    """One Panda env with a `task_description` (module level so async vector-env workers can unpickle it)."""
    env = PandaSuite().make_env(task, goal_index, image_size, action_mode=action_mode)
    return TaskDescription(env, task_info(task).description)


def policy_action_mode(policy_path: str | None) -> str | None:
    """The action mode recorded in the `config.json` of a local policy folder (`delta` if it records none);
    None without a local folder (e.g. a Hub repo id: then `--env.action_mode` decides, default delta)."""
    import json
    from pathlib import Path

    from affordhub.evaluation.policies import DEFAULT_ACTION_MODE

    config = Path(policy_path).expanduser() / "config.json" if policy_path else None
    if config is None or not config.is_file():
        return None
    try:
        return json.loads(config.read_text()).get("action_mode") or DEFAULT_ACTION_MODE
    except (OSError, ValueError) as err:
        raise ValueError(f"{config}: cannot be read ({type(err).__name__}: {err})") from None


@EnvConfig.register_subclass("affordhub")
@dataclass
class AffordhubEnvConfig(EnvConfig):
    """lerobot-eval config of the affordhub Panda tasks; `task` is one task or a comma-separated list."""

    task: str | None = "push,pick_place,stack"
    fps: int = 10
    image_size: int = 64
    random_goals: bool = False  # one randomized-goal env per task instead of one env per test goal
    # "delta" | "position"; None: the mode recorded by --policy.path's config.json (delta if none). A mode given
    # here that differs from the policy's is an error.
    action_mode: str | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "pixels": OBS_IMAGE,
            "agent_pos": OBS_STATE,
            "goal_image": OBS_GOAL_IMAGE,
        }
    )

    def __post_init__(self):
        from lerobot.configs.parser import get_path_arg

        from affordhub.evaluation.policies import DEFAULT_ACTION_MODE, check_action_mode

        recorded = policy_action_mode(get_path_arg("policy"))
        if recorded is not None:
            self.action_mode = check_action_mode(recorded, self.action_mode, "--policy.path")
        else:
            self.action_mode = check_action_mode(self.action_mode or DEFAULT_ACTION_MODE, None, "--env.action_mode")
        if self.action_mode == "position":
            self.fps = 2  # one 0.5 s position step per frame
        image = PolicyFeature(type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3))
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(4,)),
            "pixels": image,
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(4,)),
            "goal_image": image,
        }

    @property
    def tasks(self) -> list[str]:
        """The task names in `task`, validated against the task registry."""
        tasks = [t.strip() for t in (self.task or "").split(",") if t.strip()]
        unknown = [t for t in tasks if t not in TASK_NAMES]
        if unknown or not tasks:
            raise ValueError(f"--env.task={self.task!r}: unknown task(s) {unknown}; valid: {','.join(TASK_NAMES)}")
        return tasks

    @property
    def package_name(self) -> str:
        return "affordhub"

    @property
    def gym_id(self) -> str:
        return task_info(self.tasks[0]).env_id

    @property
    def gym_kwargs(self) -> dict:
        return {
            "goal_index": None if self.random_goals else 0,
            "image_size": self.image_size,
            "render_mode": "rgb_array",
            "action_mode": self.action_mode,
        }

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """`{task: {goal_index: VectorEnv of n_envs}}` over the requested tasks and their test goals."""
        from gymnasium.vector import AutoresetMode

        env_cls = gym.vector.AsyncVectorEnv if (use_async_envs and n_envs > 1) else gym.vector.SyncVectorEnv
        extra = {"context": "forkserver"} if env_cls is gym.vector.AsyncVectorEnv else {}
        suites: dict[str, dict[int, gym.vector.VectorEnv]] = {}
        for task in self.tasks:
            if self.random_goals:
                goals: list[int | None] = [None]
            else:
                probe = make_task_env(task, 0, self.image_size, self.action_mode)
                goals = list(range(int(probe.unwrapped.task.num_test_goals)))
                probe.close()
            suites[task] = {
                -1 if goal is None else goal: env_cls(
                    [partial(make_task_env, task, goal, self.image_size, self.action_mode)] * n_envs,
                    autoreset_mode=AutoresetMode.SAME_STEP,
                    **extra,
                )
                for goal in goals
            }
        return suites

    def get_env_processors(self):
        """Put the goal image in the policy's layout; actions pass through."""
        return PolicyProcessorPipeline(steps=[GoalImageToPolicyFormat()]), PolicyProcessorPipeline(steps=[])
