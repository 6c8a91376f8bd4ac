"""Scripted experts on privileged state: phase machines driving P-controllers on the end effector.

Each expert reads the true object and end-effector positions from a `TableTopSim` and returns a (4,) float32
action in [-1, 1] for the env's action mode (`action_mode=`): in "delta" mode (dx, dy, dz, gripper +1 close /
-1 open), `a = clip((target - ee) / 0.04, -1, 1)`; in "position" mode the next waypoint `ee + clip(target - ee,
±POSITION_EXPERT_STEP)` as a position in the box (`scene.position_action`), heights capped below its ceiling.
They are written against explicit targets (an object index and a goal), so the passive-data generator reuses
them for arbitrary objects; `make_expert(env)` binds one to a gymnasium env's task and current goal.

Recipes (docs/sim.md has the measured success):
- push: gripper closed; above a point behind the object on the goal line -> down to 2 cm -> push toward the
  goal; back off and re-plan when more than 2 cm off the line or past the object.
- pick_place: hover 8 cm above, open, until aligned within 3 mm -> descend to the object centre + 5 mm ->
  close for 4 steps -> lift to the goal height + 8 cm -> carry until the object is over the goal -> lower;
  a drop (object more than 3 cm from the gripper) restarts.
- stack: pick_place onto the bottom object -> open -> wait 1.2 s -> retreat upward.

`make_expert(env, table_goals="push")` is a diagnostic option: a pick_place episode whose goal rests on the table
is pushed there (the push recipe) instead of picked and placed, so that demonstrations use one behaviour per goal
image (a cube moved across the table is always a push; picks only where the goal needs lifting or stacking).
The default, `"task"`, is each task's own expert (the one evaluations and simulated data use).
"""

from __future__ import annotations

import numpy as np

from affordhub.sim import ACTION_MODES
from affordhub.sim.scene import (
    MAX_EE_STEP,
    POSITION_BOX_HIGH,
    WORKSPACE_HIGH,
    TableTopSim,
    position_action,
)

CLOSE, OPEN = 1.0, -1.0
SAFE_HEIGHT = 0.08  # above the object when moving sideways
PUSH_HEIGHT = 0.02
POSITION_EXPERT_STEP = 0.08  # m per axis per position-mode step (0.5 s): gentle enough to carry a grasped object


def move_toward(sim: TableTopSim, target: np.ndarray, gripper: float, action_mode: str = "delta") -> np.ndarray:
    """The action that moves the end effector toward `target` (at most one expert step) with a gripper command."""
    offset = np.asarray(target, float) - sim.ee_position()
    if action_mode == "position":
        xyz = position_action(sim.ee_position() + np.clip(offset, -POSITION_EXPERT_STEP, POSITION_EXPERT_STEP))
    else:
        xyz = np.clip(offset / MAX_EE_STEP, -1.0, 1.0)
    return np.array([*xyz, gripper], dtype=np.float32)


def height_ceiling(action_mode: str) -> float:
    """The highest end-effector position an expert plans for in `action_mode` (the position box's ceiling)."""
    if action_mode not in ACTION_MODES:
        raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {', '.join(ACTION_MODES)}")
    return float(POSITION_BOX_HIGH[2] if action_mode == "position" else WORKSPACE_HIGH[2])


class PushExpert:
    """Push object `index` until its centre is at `goal_xy` (gripper closed)."""

    def __init__(self, sim: TableTopSim, index: int, goal_xy: np.ndarray, action_mode: str = "delta"):
        self.sim, self.index, self.goal_xy = sim, index, np.asarray(goal_xy, float)[:2]
        self.action_mode = action_mode
        height_ceiling(action_mode)  # validates the mode
        self.reset()

    def reset(self) -> None:
        """Start over from the first phase."""
        self.phase = "rise"

    def _line(self) -> tuple[np.ndarray, np.ndarray, float]:
        block = self.sim.object_positions()[self.index, :2]
        direction = self.goal_xy - block
        distance = float(np.linalg.norm(direction))
        return block, direction / max(distance, 1e-9), distance

    def act(self) -> np.ndarray:
        """The next action."""
        sim, ee = self.sim, self.sim.ee_position()
        half = sim.objects[self.index].half_size
        block, direction, distance = self._line()
        behind = block - (half + 0.03) * direction
        if self.phase == "push":
            relative = ee[:2] - block
            along = float(relative @ direction)
            lateral = float(np.linalg.norm(relative - along * direction))
            if distance > 0.01 and (lateral > 0.02 or along > -half):
                self.phase = "rise"
        if self.phase == "rise":
            if ee[2] > SAFE_HEIGHT - 0.01:
                self.phase = "approach"
            else:
                return move_toward(sim, [ee[0], ee[1], SAFE_HEIGHT], CLOSE, self.action_mode)
        if self.phase == "approach":
            if np.linalg.norm(ee[:2] - behind) < 0.01:
                self.phase = "descend"
            else:
                return move_toward(sim, [*behind, SAFE_HEIGHT], CLOSE, self.action_mode)
        if self.phase == "descend":
            if abs(ee[2] - PUSH_HEIGHT) < 0.006:
                self.phase = "push"
            else:
                return move_toward(sim, [*behind, PUSH_HEIGHT], CLOSE, self.action_mode)
        target = self.goal_xy - (half + 0.005) * direction
        return move_toward(sim, [*target, PUSH_HEIGHT], CLOSE, self.action_mode)


class PickPlaceExpert:
    """Grasp object `index` and bring its centre to `goal` (3-D); `release=True` lets go and retreats (stacking)."""

    def __init__(
        self, sim: TableTopSim, index: int, goal: np.ndarray, release: bool = False, action_mode: str = "delta"
    ):
        self.sim, self.index, self.goal, self.release = sim, index, np.asarray(goal, float), release
        self.action_mode = action_mode
        self.ceiling = height_ceiling(action_mode)
        self.reset()

    def reset(self) -> None:
        """Start over from the first phase."""
        self.phase = "hover"
        self.counter = 0
        self.grasp_offset = np.array([0.0, 0.0, 0.005])  # end effector minus object centre while held

    def act(self) -> np.ndarray:
        """The next action."""
        sim, ee = self.sim, self.sim.ee_position()
        block = sim.object_positions()[self.index]
        carrying = self.phase in ("lift", "carry", "lower")
        if carrying and np.linalg.norm(block - (ee - self.grasp_offset)) > 0.03:
            self.phase = "hover"  # dropped: start again
        if self.phase == "hover":
            above = block + np.array([0.0, 0.0, SAFE_HEIGHT])
            if np.linalg.norm(ee[:2] - block[:2]) < 0.003 and abs(ee[2] - above[2]) < 0.03:
                self.phase = "descend"
            else:
                return move_toward(sim, above, OPEN, self.action_mode)
        if self.phase == "descend":
            grasp = block + np.array([0.0, 0.0, 0.005])
            if np.linalg.norm(ee[:2] - block[:2]) > 0.008:
                self.phase = "hover"
                return move_toward(sim, block + np.array([0.0, 0.0, SAFE_HEIGHT]), OPEN, self.action_mode)
            if np.linalg.norm(ee - grasp) < 0.004:
                self.phase, self.counter = "close", 0
            else:
                return move_toward(sim, grasp, OPEN, self.action_mode)
        if self.phase == "close":
            self.counter += 1
            if self.counter > 4:
                self.phase = "lift"
                self.grasp_offset = ee - block
            else:
                return move_toward(sim, ee, CLOSE, self.action_mode)
        carry_height = min(self.goal[2] + SAFE_HEIGHT, self.ceiling - self.grasp_offset[2] - 0.005)
        if self.phase == "lift":
            if ee[2] > carry_height + self.grasp_offset[2] - 0.01:
                self.phase = "carry"
            else:
                return move_toward(sim, [ee[0], ee[1], carry_height + self.grasp_offset[2]], CLOSE, self.action_mode)
        if self.phase == "carry":
            if np.linalg.norm(block[:2] - self.goal[:2]) < 0.006:
                self.phase = "lower"
            else:
                target = np.array([*self.goal[:2], carry_height]) + self.grasp_offset
                return move_toward(sim, target, CLOSE, self.action_mode)
        if self.phase == "lower":
            if np.linalg.norm(block - self.goal) < 0.006 and self.release:
                self.phase, self.counter = "open", 0
            else:
                return move_toward(sim, self.goal + self.grasp_offset, CLOSE, self.action_mode)
        if self.phase == "open":
            self.counter += 1
            if self.counter > 12:
                self.phase = "retreat"
            return move_toward(sim, ee, OPEN, self.action_mode)
        return move_toward(
            sim, [ee[0], ee[1], min(self.goal[2] + 0.1, self.ceiling)], OPEN, self.action_mode
        )  # retreat


class StackExpert(PickPlaceExpert):
    """Put object `top` on object `bottom` and let go."""

    def __init__(self, sim: TableTopSim, top: int, bottom: int, clearance: float = 0.004, action_mode: str = "delta"):
        self.bottom, self.clearance = bottom, clearance
        super().__init__(sim, top, self._goal(sim, top), release=True, action_mode=action_mode)

    def _goal(self, sim: TableTopSim, top: int) -> np.ndarray:
        height = sim.objects[top].half_size + sim.objects[self.bottom].half_size + self.clearance
        return sim.object_positions()[self.bottom] + np.array([0.0, 0.0, height])

    def act(self) -> np.ndarray:
        """The next action (the goal follows the bottom object until the top one is released)."""
        if self.phase not in ("open", "retreat"):
            self.goal = self._goal(self.sim, self.index)
        return super().act()


TABLE_GOAL_BEHAVIOURS = ("task", "push")
ON_TABLE_TOLERANCE = 0.005  # m: a goal centre this close to the object's resting height is on the table


class TaskExpert:
    """The scripted expert for a `PandaEnv`'s task; call `reset()` after each `env.reset()`, `act()` every step.

    `table_goals`: "task" (default) uses the task's own expert; "push" pushes a pick_place goal that rests on the
    table instead of picking it up (see the module docstring).
    """

    def __init__(self, env, table_goals: str = "task"):
        self.env = env.unwrapped
        if self.env.task is None:
            raise ValueError("the exploration env has no task, so there is no expert for it")
        if table_goals not in TABLE_GOAL_BEHAVIOURS:
            raise ValueError(f"unknown table_goals {table_goals!r}; choose one of {', '.join(TABLE_GOAL_BEHAVIOURS)}")
        self.table_goals = table_goals
        self.policy = None
        self._episode = None

    def reset(self) -> None:
        """Bind to the env's current episode (goal and objects)."""
        env = self.env
        if env.sim is None or env.episode is None:
            raise RuntimeError("reset the env before the expert")
        self._episode = env.episode
        if self.table_goals == "push" and env.task.name == "pick_place" and self._goal_on_table():
            goal_xy = env.episode.goal_positions[0, :2]
            self.policy = PushExpert(env.sim, 0, goal_xy, action_mode=env.action_mode)
        else:
            self.policy = env.task.make_expert(env.sim, env.episode, action_mode=env.action_mode)

    def _goal_on_table(self) -> bool:
        goal_height = float(self.env.episode.goal_positions[0, 2])
        return abs(goal_height - self.env.sim.objects[0].half_size) < ON_TABLE_TOLERANCE

    def act(self) -> np.ndarray:
        """The expert's (4,) float32 action for the env's current state."""
        if self.env.episode is not self._episode:  # a new episode started without reset(): bind to it
            self.reset()
        return self.policy.act()


def make_expert(env, table_goals: str = "task") -> TaskExpert:
    """The scripted expert for `env`'s task (push, pick_place or stack); `table_goals`: see `TaskExpert`."""
    return TaskExpert(env, table_goals)
