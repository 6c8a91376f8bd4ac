"""Goal-reaching tasks on the table-top scene: push, pick_place and stack.

Each task defines its default objects, its fixed test goals (like the paper's 2 test goals per task), a sampler
for the initial state and goal, a success predicate on the true object state, the scripted expert of an
evaluation episode, and the scripted interaction (and when it counts as done) that simulated data shows.
Its title, env id and episode length are its row in `affordhub.sim.registry`, which also makes tasks by name
(`make_task`); this module does not import the registry.

- Test goals (`goal_index` = 0, 1): fixed start and goal configurations; each seed moves the start positions by
  up to ±1.5 cm and the yaw by up to ±10°, so repeated trials differ like real ones. The goal is fixed (for
  stack it sits on the bottom block wherever that starts).
- `goal_index=None`: start and goal drawn uniformly in the object area from the seed.

Success thresholds (documented in docs/sim.md):
- push: object centre within 5 cm of the goal in xy;
- pick_place: object centre within 5 cm of the goal in 3-D (goals may be in the air: the gripper must hold it);
- stack: top object within 2 cm of the bottom one in xy, resting on it (height gap within 5 mm of the two
  half-heights), bottom object on the table, and released (no finger contact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from affordhub.sim.experts import PickPlaceExpert, PushExpert, StackExpert
from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW, ObjectSpec, TableTopSim

START_JITTER = 0.015  # metres, per axis, on the test-goal start positions
YAW_JITTER = math.radians(10)
MIN_SEPARATION = 0.08  # between object centres at sampling time


@dataclass
class EpisodeConfig:
    """One episode's initial object poses and the goal configuration rendered as the goal image."""

    positions: np.ndarray  # (n, 3) initial object centres
    yaws: np.ndarray  # (n,)
    goal_positions: np.ndarray  # (n, 3) object centres in the goal configuration
    goal_yaws: np.ndarray  # (n,)
    goal_ee_position: np.ndarray | None = None  # where the gripper is in the goal image (None: start pose)
    goal_gripper_opening: float = 0.08


@dataclass
class ScriptedInteraction:
    """One scripted interaction of simulated data: the expert acting on `target` (and `other`) and its goal."""

    expert: Any
    instruction: str  # the episode's task sentence
    target: int  # index of the object acted on
    other: int  # index of a second object (stack: the bottom one)
    goal: np.ndarray | None  # push: xy; pick_place: xyz; stack: None (the other object)


def sample_free_positions(
    rng: np.random.Generator,
    count: int,
    occupied: list[np.ndarray],
    min_separation: float = MIN_SEPARATION,
    segment: tuple[np.ndarray, np.ndarray] | None = None,
    max_tries: int = 2000,
) -> list[np.ndarray]:
    """`count` xy points in the object area at least `min_separation` from `occupied` and from an optional segment."""
    points: list[np.ndarray] = []
    for _ in range(max_tries):
        if len(points) == count:
            return points
        candidate = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH)
        if any(np.linalg.norm(candidate - p[:2]) < min_separation for p in [*occupied, *points]):
            continue
        if segment is not None and _distance_to_segment(candidate, *segment) < min_separation:
            continue
        points.append(candidate)
    raise RuntimeError(f"could not place {count} objects {min_separation} m apart in the object area")


def _distance_to_segment(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    direction = end[:2] - start[:2]
    t = np.clip(np.dot(point - start[:2], direction) / max(np.dot(direction, direction), 1e-12), 0.0, 1.0)
    return float(np.linalg.norm(point - (start[:2] + t * direction)))


def on_table(xy: np.ndarray, obj: ObjectSpec) -> np.ndarray:
    """The centre of `obj` resting on the table at `xy`."""
    return np.array([xy[0], xy[1], obj.half_size])


class Task:
    """A goal-reaching task: objects[0] (and objects[1] for stack) are the task objects, the rest distractors."""

    name: ClassVar[str]
    default_objects: ClassVar[tuple[str, ...]]
    num_task_objects: ClassVar[int] = 1
    test_starts: ClassVar[tuple[tuple[tuple[float, float], ...], ...]]  # per test goal: start xy per task object
    test_goals: ClassVar[tuple[tuple[float, ...], ...]]

    @property
    def num_test_goals(self) -> int:
        """How many fixed test goal configurations the task has."""
        return len(self.test_starts)

    def check_objects(self, objects: list[ObjectSpec]) -> None:
        """Raise ValueError when there are too few objects for the task."""
        if len(objects) < self.num_task_objects:
            raise ValueError(f"task {self.name} needs at least {self.num_task_objects} objects, got {len(objects)}")

    def check_goal_index(self, goal_index: int | None) -> None:
        """Raise ValueError unless `goal_index` is None or a valid test goal."""
        if goal_index is not None and not 0 <= goal_index < self.num_test_goals:
            raise ValueError(
                f"goal_index {goal_index} is out of range for task {self.name} "
                f"(it has {self.num_test_goals} test goals; None = randomized)"
            )

    def sample(self, rng: np.random.Generator, objects: list[ObjectSpec], goal_index: int | None) -> EpisodeConfig:
        """Draw the initial state and goal for one episode."""
        self.check_goal_index(goal_index)
        k = self.num_task_objects
        if goal_index is None:
            starts, goal = self._random_starts_and_goal(rng, objects)
        else:
            starts = [np.array(xy) + rng.uniform(-START_JITTER, START_JITTER, 2) for xy in self.test_starts[goal_index]]
            goal = np.array(self.test_goals[goal_index], dtype=float) if self.test_goals else None
        segment = (starts[0], goal) if goal is not None else None
        distractors = sample_free_positions(
            rng, len(objects) - k, [*starts] + ([goal] if goal is not None else []), segment=segment
        )
        positions = np.array([on_table(xy, obj) for xy, obj in zip([*starts, *distractors], objects)])
        yaws = rng.uniform(-YAW_JITTER, YAW_JITTER, len(objects))
        return self._goal_configuration(positions, yaws, goal, objects)

    def _random_starts_and_goal(self, rng, objects):
        raise NotImplementedError

    def _goal_configuration(self, positions, yaws, goal, objects) -> EpisodeConfig:
        raise NotImplementedError

    def is_success(self, sim: TableTopSim, config: EpisodeConfig) -> bool:
        """The success predicate on the true object state."""
        raise NotImplementedError

    def instruction(self, objects: list[ObjectSpec]) -> str:
        """A sentence describing the task, e.g. `push the red block to the goal`."""
        raise NotImplementedError

    def make_expert(self, sim: TableTopSim, config: EpisodeConfig, action_mode: str = "delta"):
        """The scripted expert (privileged state) that solves this episode: `expert.act() -> action`."""
        raise NotImplementedError

    def scripted_interaction(
        self, rng: np.random.Generator, sim: TableTopSim, positions: np.ndarray, target: int, other: int
    ) -> ScriptedInteraction:
        """Draw a goal for acting on object `target` of a simulated-data scene (objects at `positions`)."""
        raise NotImplementedError

    def interaction_done(self, sim: TableTopSim, interaction: ScriptedInteraction) -> bool:
        """Whether simulated data's interaction happened (pushes and placements tighter than `is_success`)."""
        raise NotImplementedError


class PushTask(Task):
    """Push objects[0] across the table to a goal position (xy within 5 cm)."""

    name = "push"
    default_objects = ("red_cube",)
    success_distance = 0.05
    interaction_distance = 0.02  # simulated data: closer than success_distance, so the data shows completed pushes
    test_starts = (((0.48, -0.10),), ((0.61, 0.10),))
    test_goals = ((0.58, 0.06), (0.47, -0.03))

    def _random_starts_and_goal(self, rng, objects):
        while True:
            start, goal = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH, (2, 2))
            if 0.10 <= np.linalg.norm(goal - start) <= 0.22:
                return [start], goal

    def _goal_configuration(self, positions, yaws, goal, objects):
        goal_positions = positions.copy()
        goal_positions[0] = on_table(goal, objects[0])
        return EpisodeConfig(positions, yaws, goal_positions, yaws.copy())

    def is_success(self, sim, config):
        distance = np.linalg.norm(sim.object_positions()[0, :2] - config.goal_positions[0, :2])
        return bool(distance < self.success_distance)

    def instruction(self, objects):
        return f"push the {objects[0].description} to the goal"

    def make_expert(self, sim, config, action_mode="delta"):
        return PushExpert(sim, 0, config.goal_positions[0, :2], action_mode=action_mode)

    def scripted_interaction(self, rng, sim, positions, target, other):
        while True:
            goal = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH)
            if 0.08 <= np.linalg.norm(goal - positions[target, :2]) <= 0.20:
                break
        return ScriptedInteraction(
            PushExpert(sim, target, goal), f"push the {sim.objects[target].description}", target, other, goal
        )

    def interaction_done(self, sim, interaction):
        position = sim.object_positions()[interaction.target]
        return bool(np.linalg.norm(position[:2] - interaction.goal) < self.interaction_distance)


class PickPlaceTask(Task):
    """Pick objects[0] up and bring it to a goal position, on the table or in the air (3-D within 5 cm)."""

    name = "pick_place"
    default_objects = ("red_cube",)
    success_distance = 0.05
    interaction_distance = 0.012  # simulated data: put down this close to the goal, and released
    max_goal_height = 0.15
    test_starts = (((0.47, 0.10),), ((0.60, -0.09),))
    # Goal heights above the resting height. Both test goals are on the table: from overhead, an object held in
    # the air is hidden under the hand, so its goal image would not show it. Randomized goals may be lifted.
    test_goals = ((0.60, -0.06, 0.0), (0.50, 0.07, 0.0))

    def _random_starts_and_goal(self, rng, objects):
        while True:
            start, goal = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH, (2, 2))
            if np.linalg.norm(goal - start) >= 0.10:
                return [start], np.array([goal[0], goal[1], rng.uniform(0.0, self.max_goal_height)])

    def _goal_configuration(self, positions, yaws, goal, objects):
        goal_positions = positions.copy()
        goal_positions[0] = goal[:3] + np.array([0.0, 0.0, objects[0].half_size])
        held = goal[2] > 0.01
        return EpisodeConfig(
            positions,
            yaws,
            goal_positions,
            yaws.copy(),
            goal_ee_position=goal_positions[0] + np.array([0.0, 0.0, 0.005]) if held else None,
            goal_gripper_opening=2 * objects[0].half_size if held else 0.08,
        )

    def is_success(self, sim, config):
        distance = np.linalg.norm(sim.object_positions()[0] - config.goal_positions[0])
        return bool(distance < self.success_distance)

    def instruction(self, objects):
        return f"pick up the {objects[0].description} and place it at the goal"

    def make_expert(self, sim, config, action_mode="delta"):
        return PickPlaceExpert(sim, 0, config.goal_positions[0], action_mode=action_mode)

    def scripted_interaction(self, rng, sim, positions, target, other):
        # Always put down and released: held up in the air, the object would be hidden under the hand.
        goal_xy = sample_free_positions(rng, 1, list(positions), min_separation=0.07)[0]
        obj = sim.objects[target]
        goal = np.array([*goal_xy, obj.half_size])
        return ScriptedInteraction(
            PickPlaceExpert(sim, target, goal, release=True),
            f"pick up the {obj.description} and put it down elsewhere",
            target,
            other,
            goal,
        )

    def interaction_done(self, sim, interaction):
        position = sim.object_positions()[interaction.target]
        return bool(
            np.linalg.norm(position - interaction.goal) < self.interaction_distance
            and not sim.fingers_touch(interaction.target)
        )


class StackTask(Task):
    """Stack objects[0] on objects[1] and let go."""

    name = "stack"
    default_objects = ("red_cube", "blue_cube")
    num_task_objects = 2
    xy_tolerance = 0.02
    height_tolerance = 0.005
    test_starts = (((0.47, -0.10), (0.60, 0.08)), ((0.62, 0.06), (0.47, -0.06)))
    test_goals = ()

    def _random_starts_and_goal(self, rng, objects):
        return sample_free_positions(rng, 2, [], min_separation=0.10), None

    def _goal_configuration(self, positions, yaws, goal, objects):
        goal_positions = positions.copy()
        goal_positions[0] = positions[1] + np.array([0.0, 0.0, objects[0].half_size + objects[1].half_size])
        goal_yaws = yaws.copy()
        goal_yaws[0] = yaws[1]
        return EpisodeConfig(positions, yaws, goal_positions, goal_yaws)

    def is_success(self, sim, config):
        return self.is_stacked(sim, 0, 1)

    def is_stacked(self, sim: TableTopSim, top_index: int, bottom_index: int) -> bool:
        """Whether object `top_index` rests, released, on object `bottom_index`, which is on the table."""
        positions = sim.object_positions()
        top, bottom = positions[top_index], positions[bottom_index]
        top_obj, bottom_obj = sim.objects[top_index], sim.objects[bottom_index]
        gap = top[2] - bottom[2]
        return bool(
            np.linalg.norm(top[:2] - bottom[:2]) < self.xy_tolerance
            and abs(gap - (top_obj.half_size + bottom_obj.half_size)) < self.height_tolerance
            and abs(bottom[2] - bottom_obj.half_size) < self.height_tolerance
            and not sim.fingers_touch(top_index)
        )

    def instruction(self, objects):
        return f"stack the {objects[0].description} on the {objects[1].description}"

    def make_expert(self, sim, config, action_mode="delta"):
        return StackExpert(sim, 0, 1, action_mode=action_mode)

    def scripted_interaction(self, rng, sim, positions, target, other):
        objects = sim.objects
        return ScriptedInteraction(
            StackExpert(sim, target, other),
            f"stack the {objects[target].description} on the {objects[other].description}",
            target,
            other,
            None,
        )

    def interaction_done(self, sim, interaction):
        return self.is_stacked(sim, interaction.target, interaction.other)
