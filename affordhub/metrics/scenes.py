"""Simulator scenes with held-out objects, their real interaction, and banks of reachable configurations.

Each scene is the first frame of a simulated passive episode (`affordhub.sim.simdata.simulate_episode`) whose
objects are drawn from the red and blue cubes that `--exclude-eval-objects` keeps out of training, plus one
distractor of another colour that training did see: 2 or 3 objects of distinct colours, at least one of them
a held-out cube. `objects="seen"` draws them from the objects training does see instead (three of distinct
colours, red and blue cubes excluded): the in-distribution reference that tells a failure to generalise to the
held-out objects from a failure of the model on any scene. The episode's last frame (the scripted push, pick-and-place or stack done, the arm retreated)
is the scene's real goal: the held-out (current, goal) pair the metrics use as the reference.

The reachable bank of a scene: configurations of the same objects after one random valid move (an object
slid or put down at a free spot of the object area, or stacked on another object), rendered by the simulator
with the arm at its start pose, as the goal frames of the passive data show it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from affordhub.metrics.segmentation import find_objects, rendered_palette

HELD_OUT_OBJECTS = (("cube", "red"), ("cube", "blue"))
SCENE_OBJECTS = ("held-out", "seen")  # which objects the scenes hold (`make_scenes(objects=...)`)
BANK_SIZE = 128
STACK_SHARE = 0.25  # share of the bank's moves that stack the moved object on another one
MIN_FREE_SEPARATION = 0.07  # metres between object centres at a free spot


@dataclass
class Scene:
    """One evaluation scene: its objects, true start and end poses, images (H, W, 3) uint8 and reachable bank."""

    index: int
    behaviour: str
    objects: list[dict]  # name, shape, color, half_size per object slot
    start_poses: np.ndarray  # (n, 4) x, y, z, yaw
    end_poses: np.ndarray  # (n, 4)
    image: np.ndarray  # the first frame: the input of a goal sampler
    real_goal: np.ndarray  # the last frame of the scripted interaction
    bank: np.ndarray = field(repr=False, default=None)  # (K, H, W, 3) reachable configurations
    bank_poses: np.ndarray = field(repr=False, default=None)  # (K, n, 4)
    object_set: str = "held-out"  # which objects the scene draws from (`SCENE_OBJECTS`)

    @property
    def colors(self) -> list[str]:
        """The objects' colour names, one per slot (distinct within a scene)."""
        return [o["color"] for o in self.objects]


def scene_pool(rng: np.random.Generator, objects: str = "held-out") -> list[tuple[str, str]]:
    """The (shape, colour) pairs a scene draws its objects from, three of distinct colours.

    "held-out": the held-out cubes plus one distractor that training sees, of another colour; "seen": three
    objects that training sees.
    """
    from affordhub.sim.simdata import object_pool

    if objects not in SCENE_OBJECTS:
        raise ValueError(f"scene objects must be one of {', '.join(SCENE_OBJECTS)}, got {objects!r}")
    seen = object_pool(None, exclude_eval_objects=True)
    if objects == "seen":
        colors = rng.choice(sorted({color for _, color in seen}), size=3, replace=False)
        return [(str(rng.choice([shape for shape, c in seen if c == color])), str(color)) for color in colors]
    held_out_colors = {color for _, color in HELD_OUT_OBJECTS}
    distractors = [pair for pair in seen if pair[1] not in held_out_colors]
    return [*HELD_OUT_OBJECTS, distractors[int(rng.integers(len(distractors)))]]


def make_scenes(
    count: int,
    seed: int = 1000,
    image_size: int = 64,
    bank_size: int = BANK_SIZE,
    progress: bool = False,
    objects: str = "held-out",
) -> list[Scene]:
    """`count` scenes (deterministic in `seed`), each with its real goal and a reachable bank of `bank_size`.

    `objects`: "held-out" (the default: every scene holds a red or blue cube, which training never shows) or
    "seen" (objects training shows; see the module docstring). Episodes whose scripted interaction failed, or whose first frame does not show every object in its
    colour (an object under the arm), are skipped and the next episode index is used.
    """
    from tqdm import tqdm

    from affordhub.sim.simdata import UnstableEpisodeError, simulate_episode

    palette = rendered_palette(image_size)
    scenes: list[Scene] = []
    index = 0
    bar = tqdm(total=count, desc="scenes", unit="scene", disable=not progress)
    while len(scenes) < count:
        if index > 20 * count + 20:
            raise RuntimeError(f"only {len(scenes)} of {count} usable scenes in {index} episodes of seed {seed}")
        rng = np.random.default_rng([seed, index, 1])
        pool = scene_pool(rng, objects)
        try:
            episode = simulate_episode(seed, index, image_size=image_size, pool=pool)
        except UnstableEpisodeError:
            index += 1
            continue
        index += 1
        meta = episode.metadata
        colors = sorted(o["color"] for o in meta["objects"])
        if not meta["success"] or sorted({b.color for b in find_objects(episode.frames[0], palette)}) != colors:
            continue
        scene = Scene(
            index=index - 1,
            behaviour=meta["behaviour"],
            objects=meta["objects"],
            start_poses=np.array(meta["start_poses"]),
            end_poses=np.array(meta["end_poses"]),
            image=episode.frames[0],
            real_goal=episode.frames[-1],
            object_set=objects,
        )
        scene.bank, scene.bank_poses = reachable_bank(
            scene, bank_size, np.random.default_rng([seed, index, 2]), image_size
        )
        scenes.append(scene)
        bar.update(1)
    bar.close()
    return scenes


def random_move(poses: np.ndarray, half_sizes: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The poses after one random valid move of one object: to a free spot on the table, or onto another object."""
    from affordhub.sim.scene import OBJECT_AREA_HIGH, OBJECT_AREA_LOW

    poses = poses.copy()
    moved = int(rng.integers(len(poses)))
    others = [i for i in range(len(poses)) if i != moved]
    yaw = rng.uniform(-np.radians(20), np.radians(20))
    if others and rng.random() < STACK_SHARE:
        below = others[int(rng.integers(len(others)))]
        top = poses[below, 2] + half_sizes[below] + half_sizes[moved]
        poses[moved] = [poses[below, 0], poses[below, 1], top, poses[below, 3]]
        return poses
    for _ in range(1000):
        xy = rng.uniform(OBJECT_AREA_LOW, OBJECT_AREA_HIGH)
        far_from_others = all(np.linalg.norm(xy - poses[i, :2]) >= MIN_FREE_SEPARATION for i in others)
        if far_from_others and np.linalg.norm(xy - poses[moved, :2]) >= 0.04:
            poses[moved] = [xy[0], xy[1], half_sizes[moved], yaw]
            return poses
    raise RuntimeError("no free spot found for a random move")


def reachable_bank(scene: Scene, size: int, rng: np.random.Generator, image_size: int = 64):
    """`size` renders of the scene after one random valid move each: (images (K, H, W, 3) uint8, poses (K, n, 4))."""
    from affordhub.sim.scene import ObjectSpec, TableTopSim

    objects = [ObjectSpec(o["shape"], o["color"], o["half_size"]) for o in scene.objects]
    half_sizes = np.array([o.half_size for o in objects])
    sim = TableTopSim(objects, max_render_size=(image_size, image_size))
    try:
        all_poses, images = [], []
        for _ in range(size):
            poses = random_move(scene.start_poses, half_sizes, rng)
            images.append(render_configuration(sim, poses, image_size))
            all_poses.append(poses)
    finally:
        sim.close()
    return np.stack(images), np.stack(all_poses)


def render_configuration(sim, poses: np.ndarray, image_size: int = 64) -> np.ndarray:
    """The overhead image of `sim`'s objects at `poses` (n, 4), the arm at its start pose, gripper open."""
    data = sim.configuration_data(poses[:, :3], poses[:, 3], None, 0.08)
    return sim.render("overhead", image_size, image_size, data=data)
