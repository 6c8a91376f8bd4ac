"""A tiny goal-reaching env suite with the `affordhub.sim` contract, for the evaluator's tests.

It is not the Panda: a point "gripper" that can drag a block on a table, rendered top-down. It honours the
parts of the contract the evaluator relies on (raw obs keys and dtypes, seeding, `is_success` /
`unstable` in info, `render()`, `task.num_test_goals`, `max_episode_steps`, a privileged expert), so the
runner can be tested in milliseconds. Chosen seeds can be made unstable or to raise, to test reporting.
The module is imported by name in spawned worker processes (pytest puts tests/ on sys.path).
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import TimeLimit

TEST_GOALS = {"push": [(0.55, 0.10), (0.45, -0.10)], "pick_place": [(0.60, -0.05), (0.40, 0.05)]}
MAX_STEPS = 25
STEP_M = 0.04
SIDE_SHAPE = (96, 128)


@dataclass(frozen=True)
class FakeTask:
    name: str
    num_test_goals: int


class FakeGoalEnv(gym.Env):
    """A point gripper (x, y, z, opening) dragging one block to a goal; success when the block is within 3 cm."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self, task: str, goal_index: int | None, image_size: int, unstable_seeds=(), crash_seeds=(), interrupt_seeds=()
    ):
        self.task = FakeTask(task, len(TEST_GOALS[task]))
        self.goal_index = goal_index
        self.image_size = image_size
        self.render_mode = "rgb_array"
        self.max_episode_steps = MAX_STEPS
        self.unstable_seeds, self.crash_seeds, self.interrupt_seeds = (
            set(unstable_seeds),
            set(crash_seeds),
            set(interrupt_seeds),
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
        image = gym.spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        self.observation_space = gym.spaces.Dict(
            {"pixels": image, "goal_image": image, "agent_pos": gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)}
        )

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.seed_value = seed
        self.t = 0
        self.ee = np.array([0.5, 0.0, 0.2])
        self.block = np.array([self.np_random.uniform(0.45, 0.6), self.np_random.uniform(-0.12, 0.12)])
        if self.goal_index is None:
            self.goal = np.array([self.np_random.uniform(0.4, 0.65), self.np_random.uniform(-0.15, 0.15)])
        else:
            self.goal = np.array(TEST_GOALS[self.task.name][self.goal_index])
        self.goal_image = self._draw(self.goal, self.ee)
        return self._obs(), {"is_success": self._success(), "unstable": False, "unstable_reason": ""}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (4,) or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be 4 finite numbers, got {action!r}")
        if self.seed_value in self.crash_seeds and self.t == 2:
            raise RuntimeError("fake simulator crash")
        if self.seed_value in self.interrupt_seeds:
            raise KeyboardInterrupt  # as if the user pressed Ctrl-C during this episode
        action = np.clip(action, -1.0, 1.0)
        self.t += 1
        grasping = np.linalg.norm(self.ee[:2] - self.block) < 0.02 and self.ee[2] < 0.03
        self.ee = np.clip(self.ee + STEP_M * action[:3], [0.3, -0.25, 0.01], [0.7, 0.25, 0.3])
        if grasping:
            self.block = self.ee[:2].copy()
        unstable = self.seed_value in self.unstable_seeds and self.t >= 3
        info = {
            "is_success": self._success(),
            "unstable": unstable,
            "unstable_reason": "NaN in qpos" if unstable else "",
        }
        return self._obs(), -float(np.linalg.norm(self.block - self.goal)), False, False, info

    def render(self):
        image = np.zeros((*SIDE_SHAPE, 3), np.uint8)
        image[:, :, 2] = 60
        col = int(np.clip((self.block[1] + 0.25) / 0.5 * (SIDE_SHAPE[1] - 1), 0, SIDE_SHAPE[1] - 1))
        image[60:70, max(0, col - 4) : col + 4] = (255, 0, 0)
        return image

    def _success(self) -> bool:
        return bool(np.linalg.norm(self.block - self.goal) < 0.03)

    def _pixel(self, xy) -> tuple[int, int]:
        s = self.image_size
        return (
            int(np.clip((xy[0] - 0.3) / 0.4 * (s - 1), 0, s - 1)),
            int(np.clip((xy[1] + 0.25) / 0.5 * (s - 1), 0, s - 1)),
        )

    def _draw(self, block, ee) -> np.ndarray:
        image = np.full((self.image_size, self.image_size, 3), 40, np.uint8)
        r, c = self._pixel(block)
        image[max(0, r - 2) : r + 2, max(0, c - 2) : c + 2] = (220, 30, 30)
        r, c = self._pixel(ee[:2])
        image[r, c] = (250, 250, 250)
        return image

    def _obs(self) -> dict:
        return {
            "pixels": self._draw(self.block, self.ee),
            "goal_image": self.goal_image,
            "agent_pos": np.array([*self.ee, 0.04], np.float32),
        }


class FakeExpert:
    """Privileged expert: above the block, down, drag it to the goal."""

    def __init__(self, env):
        self.env = env.unwrapped

    def reset(self) -> None:
        pass

    def act(self) -> np.ndarray:
        env = self.env
        dragging = np.linalg.norm(env.ee[:2] - env.block) < 0.02 and env.ee[2] < 0.03
        if dragging:
            target = np.array([*env.goal, 0.02])
        elif np.linalg.norm(env.ee[:2] - env.block) < 0.005:
            target = np.array([*env.block, 0.02])
        else:
            target = np.array([*env.block, 0.1])
        return np.clip(np.append((target - env.ee) / STEP_M, 1.0), -1, 1).astype(np.float32)


@dataclass(frozen=True)
class FakeSuite:
    """An `EnvSuite` of fake envs; `unstable_seeds` / `crash_seeds` / `interrupt_seeds` make those episodes blow up."""

    unstable_seeds: tuple[int, ...] = ()
    crash_seeds: tuple[int, ...] = ()
    interrupt_seeds: tuple[int, ...] = ()

    def task_names(self) -> tuple[str, ...]:
        return tuple(TEST_GOALS)

    def make_env(self, task, goal_index, image_size, action_mode="delta"):
        env = FakeGoalEnv(task, goal_index, image_size, self.unstable_seeds, self.crash_seeds, self.interrupt_seeds)
        return TimeLimit(env, max_episode_steps=MAX_STEPS)

    def make_expert(self, env):
        return FakeExpert(env)


def test_fake_env_follows_the_contract():
    env = FakeSuite().make_env("push", 1, 32)
    obs, info = env.reset(seed=3)
    assert obs["pixels"].shape == obs["goal_image"].shape == (32, 32, 3) and obs["pixels"].dtype == np.uint8
    assert obs["agent_pos"].shape == (4,) and "is_success" in info
    assert env.unwrapped.task.num_test_goals == 2 and env.unwrapped.max_episode_steps == MAX_STEPS
    expert = FakeSuite().make_expert(env)
    expert.reset()
    for _ in range(MAX_STEPS):
        obs, _, terminated, truncated, info = env.step(expert.act())
        if terminated or truncated:
            break
    assert info["is_success"] and truncated
    again, _ = env.reset(seed=3)
    assert np.array_equal(again["pixels"], FakeSuite().make_env("push", 1, 32).reset(seed=3)[0]["pixels"])
