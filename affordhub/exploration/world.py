"""The exploration scene: the evaluation cubes plus a randomized extra object, reset every episode, no task.

Each episode (the paper: "reset the scene after T steps ... introducing new objects and/or changing the position
of existing objects") draws, from its own seed:
- the red and blue cubes of the evaluation scenes (which the affordance model never saw) and one extra object
  (shape, colour, size from the passive-data pool, so no evaluation object), at random places and yaws;
- the arm at its retreated start pose, so the first frame o_1 shows the whole scene (the goal samplers'
  conditioning image).

Actions are the paper's: the end effector's (x, y, z) *position* in the simulator's position box plus the
gripper (`TableTopSim.move_to`, one 0.5 s step each). At the end of an episode the arm retreats out of view
(`TableTopSim.retreat`, not a policy action) and that frame is the episode's last: the hindsight goal looks
like the test goals, which are rendered with the arm retreated.

`oracle_goal` renders a configuration the scene can really reach (an object pushed, put elsewhere or stacked
on another), with the arm retreated: the upper bound of any goal sampler.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from affordhub.sim.scene import ObjectSpec, TableTopSim, position_target
from affordhub.sim.tasks import on_table, sample_free_positions

EVAL_OBJECTS = ("red_cube", "blue_cube")
EXTRA_HALF_SIZE = (0.017, 0.023)
YAW_RANGE = np.radians(30)
ORACLE_BEHAVIOURS = ("push", "place", "stack")


@dataclass
class SceneDraw:
    """The objects and their initial poses of one episode."""

    objects: list[ObjectSpec]
    positions: np.ndarray  # (n, 3)
    yaws: np.ndarray  # (n,)


@dataclass
class OracleGoal:
    """A reachable goal configuration and the behaviour that reaches it."""

    behaviour: str
    object_index: int
    positions: np.ndarray  # (n, 3) object centres in the goal
    yaws: np.ndarray
    other_index: int | None = None  # stack: the object it goes on
    image: np.ndarray | None = field(default=None, repr=False)


def draw_scene(rng: np.random.Generator) -> SceneDraw:
    """The red and blue cubes and one extra object from the passive-data pool, placed at least 8 cm apart."""
    from affordhub.sim.simdata import object_pool

    pool = object_pool(exclude_eval_objects=True)
    shape, color = pool[int(rng.integers(len(pool)))]
    extra = ObjectSpec(shape, color, half_size=round(float(rng.uniform(*EXTRA_HALF_SIZE)), 4))
    objects = [ObjectSpec.from_name(name) for name in EVAL_OBJECTS] + [extra]
    xy = sample_free_positions(rng, len(objects), [])
    positions = np.array([on_table(p, obj) for p, obj in zip(xy, objects)])
    yaws = rng.uniform(-YAW_RANGE, YAW_RANGE, len(objects))
    return SceneDraw(objects, positions, yaws)


def draw_oracle_goal(rng: np.random.Generator, scene: SceneDraw) -> OracleGoal:
    """A configuration reachable from `scene`: one object pushed 8-20 cm, put down elsewhere, or stacked."""
    from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW

    behaviour = ORACLE_BEHAVIOURS[int(rng.integers(len(ORACLE_BEHAVIOURS)))]
    n = len(scene.objects)
    index = int(rng.integers(n))
    positions, yaws = scene.positions.copy(), scene.yaws.copy()
    others = [positions[i] for i in range(n) if i != index]
    if behaviour == "stack":
        other = int(rng.choice([i for i in range(n) if i != index]))
        positions[index] = positions[other] + np.array(
            [0.0, 0.0, scene.objects[index].half_size + scene.objects[other].half_size]
        )
        yaws[index] = yaws[other]
        return OracleGoal(behaviour, index, positions, yaws, other_index=other)
    for _ in range(2000):
        if behaviour == "push":
            candidate = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH)
            if not 0.08 <= np.linalg.norm(candidate - positions[index, :2]) <= 0.20:
                continue
            if any(np.linalg.norm(candidate - p[:2]) < 0.07 for p in others):
                continue
        else:
            candidate = sample_free_positions(rng, 1, others + [positions[index]], min_separation=0.07)[0]
        positions[index] = on_table(candidate, scene.objects[index])
        return OracleGoal(behaviour, index, positions, yaws)
    raise RuntimeError("could not place an oracle goal in the object area")


class ExplorationWorld:
    """One simulator per extra-object shape, restyled per episode (bit-identical to a fresh compile)."""

    def __init__(self, image_size: int = 64):
        self.image_size = int(image_size)
        self._sims: OrderedDict[tuple[str, ...], TableTopSim] = OrderedDict()
        self.sim: TableTopSim | None = None
        self.scene: SceneDraw | None = None

    def _sim_for(self, objects: list[ObjectSpec]) -> TableTopSim:
        key = tuple(obj.shape for obj in objects)
        sim = self._sims.get(key)
        if sim is None:
            sim = self._sims[key] = TableTopSim(objects, max_render_size=(self.image_size, self.image_size))
        else:
            sim.restyle(objects)
        return sim

    def reset(self, scene: SceneDraw) -> np.ndarray:
        """Start an episode in `scene`; returns the first overhead frame (S, S, 3) uint8."""
        self.scene = scene
        self.sim = self._sim_for(scene.objects)
        self.sim.reset(scene.positions, scene.yaws)
        return self.render()

    def render(self) -> np.ndarray:
        """The overhead camera image now."""
        return self.sim.render("overhead", self.image_size, self.image_size)

    def state(self) -> np.ndarray:
        """End-effector x, y, z and gripper opening (the env's `agent_pos`)."""
        return np.array([*self.sim.ee_position(), self.sim.gripper_opening()], np.float32)

    def step(self, action: np.ndarray) -> np.ndarray:
        """One position-mode action in [-1, 1]^4 (x, y, z in the position box; gripper +1 closed); the next frame."""
        action = np.clip(np.asarray(action, float), -1.0, 1.0)
        self.sim.move_to(position_target(action[:3]), float(action[3]))
        return self.render()

    def finish(self) -> np.ndarray:
        """Retreat the arm out of view (not a policy action); the final frame, the episode's hindsight goal."""
        for _ in self.sim.retreat():
            pass
        return self.render()

    def object_positions(self) -> np.ndarray:
        """(n, 3) object centres now."""
        return self.sim.object_positions().copy()

    def unstable(self) -> str:
        """Why the simulation went wrong, or ''."""
        return self.sim.instability()

    def render_configuration(self, positions: np.ndarray, yaws: np.ndarray) -> np.ndarray:
        """The overhead image of the current scene's objects at `positions` / `yaws`, arm retreated."""
        data = self.sim.configuration_data(positions, yaws, None, 0.08)
        return self.sim.render("overhead", self.image_size, self.image_size, data=data)

    def close(self) -> None:
        """Release every simulator's renderers."""
        for sim in self._sims.values():
            sim.close()
        self._sims.clear()


def step_and_record(world: ExplorationWorld, action: np.ndarray, arrays: dict[str, list], steps: int):
    """Take `action` in `world`, appending it and the object positions to `arrays` (and, before the episode's last of
    `steps` steps, the new frame and state); returns (the new frame, why the simulation went unstable or "")."""
    arrays["actions"].append(action.astype(np.float32))
    image = world.step(action)
    arrays["positions"].append(world.object_positions())
    unstable = world.unstable()
    if not unstable and len(arrays["actions"]) < steps:
        arrays["frames"].append(image)
        arrays["states"].append(world.state())
    return image, unstable
