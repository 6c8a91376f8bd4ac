"""Simulated passive interaction data: scripted pushes, lifts and stacks with randomized objects.

Each episode is drawn from `numpy.random.default_rng([seed, index])`, so episode `index` of a given seed is
always the same, whatever the number of workers or a resume. An episode:
- 2 to 4 objects from the object pool (shape x colour, half-size 1.7-2.3 cm, yaw within ±20°), placed
  at least 8 cm apart in the object area; the first is acted on, the others are distractors (for a stack the
  first goes on the second);
- a behaviour, one of the registered tasks (`affordhub.sim.registry`): its `Task.scripted_interaction` (push
  to a random spot 8-20 cm away, pick up and put down elsewhere, or stack) run by the scripted expert until
  `Task.interaction_done` (at most `MAX_STEPS` steps), then the arm's retreat (`TableTopSim.retreat`, as the
  envs' `retreat=True`), so the last frame shows the result with the arm out of view;
- frames from the same overhead camera as the evaluation envs, at 10 Hz, with the state (ee xyz, gripper
  opening) and the executed action per frame. The retreat frames, from `metadata["retreat_from_frame"]` on,
  are not expert actions: their action is the displacement the retreat made (as a delta action, gripper open),
  the last frame's is "hold still";
- per-episode provenance: the objects, their true start and end poses, and the interaction statistics
  (`metadata["interaction"]`, `affordhub.sim.interaction`).

`exclude_eval_objects` removes the (shape, colour) pairs of the evaluation scenes (red and blue cubes), so a
model trained on the data can be tested on scenes with unseen objects.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.sim.interaction import interaction_stats, summarize_interactions
from affordhub.sim.registry import TASK_NAMES, make_task
from affordhub.sim.scene import COLORS, MAX_EE_STEP, SHAPES, ObjectSpec, TableTopSim
from affordhub.sim.tasks import on_table, sample_free_positions

BEHAVIOURS = TASK_NAMES  # each episode shows one registered task's scripted interaction
MAX_STEPS = 72  # expert steps; the retreat adds its own frames (typically 10-17)


def eval_object_pairs() -> set[tuple[str, str]]:
    """The (shape, colour) pairs used in the evaluation scenes of all tasks."""
    pairs = set()
    for task in TASK_NAMES:
        for name in make_task(task).default_objects:
            spec = ObjectSpec.from_name(name)
            pairs.add((spec.shape, spec.color))
    return pairs


def object_pool(selection: list[str] | None = None, exclude_eval_objects: bool = True) -> list[tuple[str, str]]:
    """The (shape, colour) pairs episodes draw from.

    `selection` entries may be shapes (`cube`), colours (`green`) or pairs (`green_cube`); None = all.
    Raises ValueError for an unknown entry or an empty pool.
    """
    everything = [(shape, color) for shape in SHAPES for color in COLORS]
    if selection:
        chosen = set()
        for entry in selection:
            entry = entry.strip()
            if entry in SHAPES:
                chosen |= {pair for pair in everything if pair[0] == entry}
            elif entry in COLORS:
                chosen |= {pair for pair in everything if pair[1] == entry}
            else:
                try:
                    spec = ObjectSpec.from_name(entry)
                except ValueError as error:
                    raise ValueError(
                        f"--objects entry {entry!r}: use a shape ({', '.join(SHAPES)}), a colour "
                        f"({', '.join(COLORS)}) or colour_shape"
                    ) from error
                chosen.add((spec.shape, spec.color))
        everything = [pair for pair in everything if pair in chosen]
    if exclude_eval_objects:
        excluded = eval_object_pairs()
        everything = [pair for pair in everything if pair not in excluded]
    if len(everything) < 2:
        raise ValueError(f"the object pool has {len(everything)} (shape, colour) pairs; episodes need at least 2")
    return everything


@dataclass
class SimulatedEpisode:
    """One generated episode (frames (T, S, S, 3) uint8, state/action (T, 4) float32)."""

    frames: np.ndarray
    state: np.ndarray
    action: np.ndarray
    task: str
    metadata: dict


class UnstableEpisodeError(AffordhubError, RuntimeError):
    """The simulation went wrong during an episode (NaN state, object through the table)."""


def simulate_episode(
    seed: int,
    index: int,
    image_size: int = 64,
    pool: list[tuple[str, str]] | None = None,
    behaviours: tuple[str, ...] = BEHAVIOURS,
) -> SimulatedEpisode:
    """Generate episode `index` of `seed` (deterministic); raises UnstableEpisodeError if the physics fails."""
    pool = pool if pool is not None else object_pool()
    rng = np.random.default_rng([seed, index])
    behaviour = behaviours[int(rng.integers(len(behaviours)))]
    count = int(rng.integers(2, 5))
    chosen = rng.choice(len(pool), size=min(count, len(pool)), replace=False)
    drawn = [ObjectSpec(pool[i][0], pool[i][1], half_size=round(float(rng.uniform(0.017, 0.023)), 4)) for i in chosen]
    # The first drawn object is acted on (for a stack: put on the second). Slots are ordered by shape so that
    # scenes with the same shapes share one cached simulation.
    order = sorted(range(len(drawn)), key=lambda i: SHAPES.index(drawn[i].shape))
    objects = [drawn[i] for i in order]
    target_index, other_index = order.index(0), order.index(1)
    xy = sample_free_positions(rng, len(objects), [])
    positions = np.array([on_table(p, obj) for p, obj in zip(xy, objects)])
    yaws = rng.uniform(-np.radians(20), np.radians(20), len(objects))

    sim = _cached_sim(objects, image_size)
    sim.reset(positions, yaws)
    start_poses = _object_poses(sim)
    scripted_task = make_task(behaviour)
    interaction = scripted_task.scripted_interaction(rng, sim, positions, target_index, other_index)
    frames, states, actions, track = [], [], [], []

    def record() -> None:
        frames.append(sim.render("overhead", image_size, image_size))
        states.append([*sim.ee_position(), sim.gripper_opening()])
        track.append(sim.object_positions().copy())

    succeeded = False
    for _ in range(MAX_STEPS):
        record()
        action = interaction.expert.act()
        actions.append(action)
        sim.step(action)
        reason = sim.instability()
        if reason:
            raise UnstableEpisodeError(reason)
        if scripted_task.interaction_done(sim, interaction):
            succeeded = True
            break
    record()
    retreat_from = len(frames) - 1  # the retreat starts from this frame: the rest are not expert actions
    for _ in sim.retreat():
        record()
    reason = sim.instability()
    if reason:
        raise UnstableEpisodeError(reason)
    moves = np.diff(np.asarray(states)[retreat_from:, :3], axis=0)
    for move in moves:  # what the retreat did, as a delta action with the gripper open
        actions.append(np.array([*np.clip(move / MAX_EE_STEP, -1.0, 1.0), -1.0], np.float32))
    actions.append(np.array([0.0, 0.0, 0.0, -1.0], np.float32))  # the last frame: hold still
    stats = interaction_stats(
        np.stack(track),
        [o.half_size for o in objects],
        touched_at_end=[sim.fingers_touch(i) for i in range(len(objects))],
    )
    metadata = {
        "seed": int(seed),
        "episode_index": int(index),
        "behaviour": behaviour,
        "objects": [{"name": o.name, "shape": o.shape, "color": o.color, "half_size": o.half_size} for o in objects],
        "target_object": target_index,
        "success": succeeded,
        "retreat_from_frame": retreat_from,
        "interaction": stats.as_dict(),
        "start_poses": start_poses,  # per object (x, y, z, yaw) in the first frame, after settling
        "end_poses": _object_poses(sim),  # and in the last frame
    }
    return SimulatedEpisode(
        frames=np.stack(frames),
        state=np.asarray(states, np.float32),
        action=np.asarray(actions, np.float32),
        task=interaction.instruction,
        metadata=metadata,
    )


def dataset_interactions(root: str | Path) -> dict:
    """`summarize_interactions` over the episodes of a simulated dataset, from its `meta/provenance.jsonl`."""
    path = Path(root) / "meta" / "provenance.jsonl"
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return summarize_interactions([r["interaction"] for r in records if "interaction" in r])


def _object_poses(sim) -> list[list[float]]:
    """Each object's true (x, y, z, yaw) in metres and radians, rounded to 0.1 mm / 1 mrad (JSON provenance)."""
    return [
        [*np.round(p, 4).tolist(), round(float(yaw), 3)] for p, yaw in zip(sim.object_positions(), sim.object_yaws())
    ]


_SIM_CACHE: OrderedDict = OrderedDict()  # (shapes, image size) -> TableTopSim, per process
SIM_CACHE_SIZE = 32  # all 31 shape multisets of 2-4 objects; ~10 MB each


def _cached_sim(objects: list[ObjectSpec], image_size: int):
    """A simulation with these objects: a cached one with the same shapes, restyled, else a new one.

    `TableTopSim.restyle` leaves the model equal to a fresh compile (tests/test_simdata.py checks it), so an
    episode does not depend on what ran before it in the process. Saves the ~0.1 s model + renderer build.
    """
    key = (tuple(obj.shape for obj in objects), image_size)
    sim = _SIM_CACHE.pop(key, None)
    if sim is None:
        sim = TableTopSim(objects, max_render_size=(image_size, image_size))
    else:
        sim.restyle(objects)
    _SIM_CACHE[key] = sim
    while len(_SIM_CACHE) > SIM_CACHE_SIZE:
        _SIM_CACHE.popitem(last=False)[1].close()
    return sim
