"""Gymnasium environments: goal-reaching with a Franka Panda from a 64×64 overhead camera.

`PandaEnv(task="push" | "pick_place" | "stack" | None)`; registered as `affordhub/PandaPush-v0`,
`affordhub/PandaPickPlace-v0`, `affordhub/PandaStack-v0` and `affordhub/PandaExplore-v0` (no task, no goal).

Observation (LeRobot env conventions: `pixels` -> observation.image, `agent_pos` -> observation.state, other
keys -> observation.<key>):
    pixels      uint8 (S, S, 3)  overhead RGB
    agent_pos   float32 (4,)     end-effector x, y, z (m) and gripper opening (m, 0..0.08)
    goal_image  uint8 (S, S, 3)  the goal configuration seen by the same camera (not in the explore env)
Action: float (4,) in [-1, 1], the last component the gripper (+1 close, -1 open). `action_mode="delta"` (default):
dx, dy, dz × 0.04 m per 10 Hz step. `action_mode="position"`: an absolute end-effector target, [-1, 1]^3 mapped
linearly onto `scene.POSITION_BOX_LOW..HIGH`, reached within each 0.5 s step (2 Hz). `retreat=True` ends every
episode with the arm retreated out of the overhead view; `start_pose="random"` draws the start of the end effector.
Reward: 1.0 on success else 0.0; the episode terminates on success or on an unstable simulation and truncates
at `max_episode_steps` (the task's, from `affordhub.sim.registry`). The gymnasium ids are registered with the same
length, so `gym.make` also wraps the env in gymnasium's `TimeLimit` and `env.spec.max_episode_steps` reports it;
the env truncates by itself too because it retreats the arm (`retreat=True`) on its last step.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from affordhub.sim import ACTION_MODES
from affordhub.sim.interaction import interaction_stats
from affordhub.sim.registry import EXPLORE, make_task, task_info
from affordhub.sim.scene import (
    CONTROL_HZ,
    PHYSICS_TIMESTEP,
    POSITION_SUBSTEPS,
    ObjectSpec,
    TableTopSim,
    position_target,
)
from affordhub.sim.tasks import (
    EpisodeConfig,
    Task,
    on_table,
    sample_free_positions,
)

EXPLORE_OBJECTS = ("red_cube", "blue_cube", "green_cylinder")
CAMERAS = ("overhead", "side")
START_POSES = ("retreated", "random")
# start_pose="random": the end effector starts uniformly in this box (above the object area, clear of the objects'
# tops), gripper open and pointing down; drawn from the episode's seed after the objects.
RANDOM_START_LOW = np.array([0.40, -0.16, 0.06])
RANDOM_START_HIGH = np.array([0.66, 0.16, 0.12])


def parse_objects(objects: Sequence[str | ObjectSpec]) -> list[ObjectSpec]:
    """Object specs from names like `red_cube` (or specs, passed through)."""
    return [obj if isinstance(obj, ObjectSpec) else ObjectSpec.from_name(obj) for obj in objects]


class PandaEnv(gym.Env):
    """A table-top Panda goal-reaching task (see the module docstring for spaces and conventions).

    Args:
        task: "push", "pick_place", "stack", or None for the exploration scene.
        goal_index: a fixed test goal in range(task.num_test_goals), or None for randomized goals.
        image_size: side of the square observation images.
        render_mode: "rgb_array" (render() returns the side camera) or None.
        render_size: (height, width) of render().
        objects: object names (`colour_shape[_sizecm]`) or `ObjectSpec`s; the first is the task object
            (stack: the first goes on the second), the rest are distractors. Default: the task's test objects.
        max_episode_steps: episode length; default the task's registry row (push 75, pick_place 100, stack 150).
        camera: the observation camera, "overhead" (default) or "side".
        action_mode: "delta" (default: a[:3] moves the end effector by up to 4 cm per 10 Hz step) or "position"
            (a[:3] is an absolute target in the position box, reached within each 0.5 s step); see docs/sim.md.
        retreat: at the end of an episode (success or time limit) the arm retreats out of the overhead view
            (`TableTopSim.retreat`) and the final observation shows the retreated scene; the final `info` says
            how many control steps the retreat took (`retreat_steps`), none of which is a policy action.
        start_pose: "retreated" (default: the end effector starts at `START_EE_POSITION`, out of view) or
            "random" (uniform in `RANDOM_START_LOW..HIGH`, from the seed).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str | None = None,
        goal_index: int | None = None,
        image_size: int = 64,
        render_mode: str | None = None,
        render_size: tuple[int, int] = (240, 320),
        objects: Sequence[str | ObjectSpec] | None = None,
        max_episode_steps: int | None = None,
        camera: str = "overhead",
        action_mode: str = "delta",
        retreat: bool = False,
        start_pose: str = "retreated",
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        if camera not in CAMERAS:
            raise ValueError(f"unknown camera {camera!r}; choose one of {', '.join(CAMERAS)}")
        if action_mode not in ACTION_MODES:
            raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {', '.join(ACTION_MODES)}")
        if start_pose not in START_POSES:
            raise ValueError(f"unknown start_pose {start_pose!r}; choose one of {', '.join(START_POSES)}")
        if not 16 <= int(image_size) <= 512:
            raise ValueError(f"image_size must be in [16, 512], got {image_size}")
        self.task: Task | None = make_task(task) if task is not None else None
        if self.task is not None:
            self.task.check_goal_index(goal_index)
        self.goal_index = goal_index
        self.image_size = int(image_size)
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.camera = camera
        self.action_mode = action_mode
        self.retreat = bool(retreat)
        self.start_pose = start_pose
        self.control_hz = CONTROL_HZ if action_mode == "delta" else round(1 / (POSITION_SUBSTEPS * PHYSICS_TIMESTEP))
        self.metadata = {**self.metadata, "render_fps": self.control_hz}
        default_objects = self.task.default_objects if self.task is not None else EXPLORE_OBJECTS
        self.objects = parse_objects(objects if objects is not None else default_objects)
        if self.task is not None:
            self.task.check_objects(self.objects)
        default_steps = (task_info(task) if task is not None else EXPLORE).max_episode_steps
        self.max_episode_steps = int(max_episode_steps or default_steps)
        image_box = spaces.Box(0, 255, (self.image_size, self.image_size, 3), np.uint8)
        observation = {"pixels": image_box, "agent_pos": spaces.Box(-np.inf, np.inf, (4,), np.float32)}
        if self.task is not None:
            observation["goal_image"] = image_box
        self.observation_space = spaces.Dict(observation)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.sim: TableTopSim | None = None
        self.episode: EpisodeConfig | None = None
        self.goal_image: np.ndarray | None = None
        self.elapsed_steps = 0
        self._object_track: list[np.ndarray] = []

    # -- gymnasium API -------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; the same seed gives exactly the same episode (poses and images). `options` is unused."""
        super().reset(seed=seed)
        if self.sim is None:
            self.sim = TableTopSim(self.objects, max_render_size=self._max_render_size())
        if self.task is not None:
            self.episode = self.task.sample(self.np_random, self.objects, self.goal_index)
        else:
            xy = sample_free_positions(self.np_random, len(self.objects), [])
            positions = np.array([on_table(p, obj) for p, obj in zip(xy, self.objects)])
            yaws = self.np_random.uniform(-np.pi / 4, np.pi / 4, len(self.objects))
            self.episode = EpisodeConfig(positions, yaws, positions.copy(), yaws.copy())
        ee_start = None
        if self.start_pose == "random":
            ee_start = self.np_random.uniform(RANDOM_START_LOW, RANDOM_START_HIGH)
        self.sim.reset(self.episode.positions, self.episode.yaws, ee_start=ee_start)
        self.elapsed_steps = 0
        self._object_track = [self.sim.object_positions().copy()]
        self.goal_image = self._render_goal() if self.task is not None else None
        reason = self.sim.instability()
        return self._observation(), self._info(reason)

    def step(self, action):
        """Apply one control step (delta: 10 Hz; position: 2 Hz); raises ValueError for NaN/inf or wrongly shaped actions.

        The last step of an episode adds `info["interaction"]` (`affordhub.sim.interaction`) and, with `retreat`,
        runs the retreat first (`info["retreat_steps"]`); `is_success` is the policy's, from before the retreat.
        """
        if self.sim is None or self.episode is None:
            raise RuntimeError("call reset() before step()")
        action = self._checked_action(action)
        if self.action_mode == "position":
            self.sim.move_to(position_target(action[:3]), action[3])
        else:
            self.sim.step(action)
        self.elapsed_steps += 1
        self._object_track.append(self.sim.object_positions().copy())
        reason = self.sim.instability()
        info = self._info(reason)
        terminated = bool(info["is_success"] or info["unstable"])
        truncated = not terminated and self.elapsed_steps >= self.max_episode_steps
        if terminated or truncated:
            if self.retreat and not reason:
                info["retreat_steps"] = sum(1 for _ in self.sim.retreat())
                self._object_track.append(self.sim.object_positions().copy())
                reason = self.sim.instability()
                if reason:
                    info.update(unstable=True, unstable_reason=reason)
            info["interaction"] = self.interaction().as_dict()
        return self._observation(), float(info["is_success"]), terminated, truncated, info

    def interaction(self):
        """The `InteractionStats` of the episode so far (object centres after every step, and after the retreat)."""
        sim = self.sim
        return interaction_stats(
            np.stack(self._object_track),
            [obj.half_size for obj in sim.objects],
            touched_at_end=[sim.fingers_touch(i) for i in range(len(sim.objects))],
        )

    def render(self):
        """The side camera image (render_size, uint8 RGB) with the goal positions marked; None without render_mode."""
        if self.render_mode is None or self.sim is None:
            return None
        height, width = self.render_size
        goals = self.episode.goal_positions if self.task is not None else None
        return self.sim.render("side", height, width, show_goals=goals is not None, goal_positions=goals)

    def close(self):
        """Release the renderers."""
        if self.sim is not None:
            self.sim.close()
            self.sim = None

    # -- internals -------------------------------------------------------------------------------------------
    def _max_render_size(self) -> tuple[int, int]:
        return max(self.render_size[0], self.image_size), max(self.render_size[1], self.image_size)

    def _checked_action(self, action) -> np.ndarray:
        try:
            array = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise ValueError(f"action must be a float array of shape (4,), got {action!r}") from error
        if array.shape != (4,):
            raise ValueError(f"action must have shape (4,) (dx, dy, dz, gripper), got shape {array.shape}")
        if not np.isfinite(array).all():
            raise ValueError(f"action contains NaN or inf: {array.tolist()}")
        return np.clip(array, -1.0, 1.0)

    def _render_goal(self) -> np.ndarray:
        episode = self.episode
        data = self.sim.configuration_data(
            episode.goal_positions, episode.goal_yaws, episode.goal_ee_position, episode.goal_gripper_opening
        )
        return self.sim.render(self.camera, self.image_size, self.image_size, data=data)

    def _observation(self) -> dict[str, np.ndarray]:
        ee = self.sim.ee_position()
        agent_pos = np.array([*ee, self.sim.gripper_opening()], dtype=np.float32)
        if not np.isfinite(agent_pos).all():  # only after an unstable step, which ends the episode
            agent_pos = np.nan_to_num(agent_pos)
        observation = {
            "pixels": self.sim.render(self.camera, self.image_size, self.image_size),
            "agent_pos": agent_pos,
        }
        if self.task is not None:
            observation["goal_image"] = self.goal_image.copy()
        return observation

    def _info(self, unstable_reason: str) -> dict:
        unstable = bool(unstable_reason)
        success = (not unstable) and self.task is not None and self.task.is_success(self.sim, self.episode)
        return {
            "is_success": bool(success),
            "unstable": unstable,
            "unstable_reason": unstable_reason,
            "elapsed_steps": self.elapsed_steps,
        }
