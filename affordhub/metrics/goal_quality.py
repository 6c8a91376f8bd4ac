"""Goal-quality metrics: does an imagined goal show the same scene after a plausible interaction?

For one input scene (whose objects and colours are known from the simulator) and the goals a sampler imagined
for it, read the objects back by colour (`affordhub.metrics.segmentation`) and measure:

- **preservation**: each input object is present in its colour (a blob of its colour of 0.4-3× its area in
  the input), or covered by another input object that moved onto it (a stack seen from above); and no object
  is **invented** (a blob of an object colour the input does not have, or a second blob of an input colour, of
  at least `INVENTED_MIN_SHARE` of the input's median object area);
- **change**: some present object moved at least `MOVED_METRES` (2 cm) in the table plane, or was stacked;
  a covered object counts as stacked on. The shares of goals that stack an object (`stack_rate`) and that
  move one on the table without a stack (`push_rate`: a push or a pick-and-place, which look alike in their
  last frame) are reported on their own: a goal model that only imagines moves on the table never shows an
  exploring robot a stack. From overhead a lift shows only as a small growth in apparent size (7 % for a 4 cm
  stack), which the VQ-VAE's own size error swamps, so a lift is read only where it ends, on the table or on
  another object (the held-out pairs' true lift share comes from the simulator's poses, `true_state`);
- **where objects go**: the present object displaced most (`mover`), its displacement and how far from the
  other objects' places it ends (`clearance_m`), which `affordhub.metrics.distribution` compares with the real
  pairs'; and, per object colour, which objects are kept and which move;
- **diversity**: mean pairwise RMSE (images in [0, 1]) between the goals of one input;
- **plausibility**: RMSE from each goal to the nearest configuration of the scene's reachable bank (the
  simulator's renders after random valid object moves), against the same distance for the input itself.

`score_goals` gives one `GoalReadback` per goal; `summarize` aggregates them into one table row.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import numpy as np

from affordhub.errors import AffordhubError
from affordhub.metrics.segmentation import Blob, Palette, find_objects, metres_per_pixel

MOVED_METRES = 0.02
PRESENT_AREA_RANGE = (0.4, 3.0)  # a goal blob of the input object's colour counts as it within this area ratio
INVENTED_MIN_SHARE = 0.35  # an invented blob is at least this share of the input's median object area
COVER_METRES = 0.025  # an object that moved to within this of a vanished one's place covers it (stack)


class SceneReadbackError(AffordhubError, ValueError):
    """The input image does not show the scene's objects, so its goals cannot be scored."""


@dataclass(frozen=True)
class GoalReadback:
    """What one goal shows relative to its input."""

    objects: int  # objects in the input
    present: int  # of them present in their colour (or covered by a stacked one)
    invented: int  # object-sized blobs the input does not explain
    moved: int  # present objects moved >= MOVED_METRES
    stacked: int  # input objects covered by another object that moved onto them
    max_displacement_m: float  # largest displacement of a present object
    colors: tuple[str, ...] = ()  # the input's object colours
    present_colors: tuple[str, ...] = ()  # of them present in their colour or covered
    mover: str | None = None  # the present object displaced most (by any distance); None when none is present
    move_m: tuple[float, float] | None = None  # its displacement (rows, columns of the image) in table metres
    clearance_m: float | None = None  # from where it ends to the nearest other object's place in the input

    @property
    def all_present(self) -> bool:
        return self.present == self.objects

    @property
    def changed(self) -> bool:
        """Some object moved >= 2 cm or was stacked on."""
        return self.moved > 0 or self.stacked > 0

    @property
    def valid_change(self) -> bool:
        """Changed, with every object kept and nothing invented: the goal an exploring robot can use."""
        return self.changed and self.all_present and self.invented == 0


def input_objects(image: np.ndarray, colors: list[str], palette: Palette) -> dict[str, Blob]:
    """The blob of each of the scene's object colours in its input image (the largest of that colour).

    Raises SceneReadbackError when an object colour is not found.
    """
    blobs = find_objects(image, palette)
    found = {}
    for color in colors:
        matching = [b for b in blobs if b.color == color]
        if not matching:
            raise SceneReadbackError(f"the input shows no {color} object")
        found[color] = matching[0]
    return found


def read_goal(goal: np.ndarray, reference: dict[str, Blob], palette: Palette) -> GoalReadback:
    """Compare the objects in goal image (H, W, 3) uint8 with the input's `reference` blobs."""
    image_size = goal.shape[0]
    blobs = find_objects(goal, palette)
    median_area = float(np.median([b.area for b in reference.values()]))
    invented_min = max(4, INVENTED_MIN_SHARE * median_area)
    low, high = PRESENT_AREA_RANGE
    matched: dict[str, Blob] = {}
    unexplained = []
    for blob in blobs:  # largest first: the largest fitting blob of an input colour is that object
        ref = reference.get(blob.color)
        if ref is not None and blob.color not in matched and low <= blob.area / ref.area <= high:
            matched[blob.color] = blob
        elif ref is None or blob.color in matched or blob.area / ref.area > high:
            unexplained.append(blob)
    displacements = {c: matched[c].distance_m(reference[c], image_size) for c in matched}
    movers = [matched[c] for c in matched if displacements[c] >= MOVED_METRES]
    covered = [
        c
        for c in reference
        if c not in matched and any(m.distance_m(reference[c], image_size) <= COVER_METRES for m in movers)
    ]
    invented = [b for b in unexplained if b.area >= invented_min]
    mover = max(displacements, key=displacements.get, default=None)
    move, clearance = None, None
    if mover is not None:
        scale = metres_per_pixel(image_size)
        end, start = matched[mover].centroid, reference[mover].centroid
        move = ((end[0] - start[0]) * scale, (end[1] - start[1]) * scale)
        others = [matched[mover].distance_m(reference[c], image_size) for c in reference if c != mover]
        clearance = min(others, default=None)
    return GoalReadback(
        objects=len(reference),
        present=len(matched) + len(covered),
        invented=len(invented),
        moved=len(movers),
        stacked=len(covered),
        max_displacement_m=max(displacements.values(), default=0.0),
        colors=tuple(reference),
        present_colors=tuple(c for c in reference if c in matched or c in covered),
        mover=mover,
        move_m=move,
        clearance_m=clearance,
    )


def score_goals(image: np.ndarray, colors: list[str], goals: np.ndarray, palette: Palette) -> list[GoalReadback]:
    """Read back every goal (N, H, W, 3) uint8 of one input image whose objects have `colors`."""
    reference = input_objects(image, colors, palette)
    return [read_goal(goal, reference, palette) for goal in goals]


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square difference of two uint8 images, on the [0, 1] scale."""
    return float(np.sqrt(np.mean((a.astype(float) / 255 - b.astype(float) / 255) ** 2)))


def diversity(goals: np.ndarray) -> float | None:
    """Mean pairwise RMSE between the goals (N, H, W, 3) of one input; None for fewer than 2 goals."""
    pairs = list(itertools.combinations(range(len(goals)), 2))
    if not pairs:
        return None
    return float(np.mean([rmse(goals[i], goals[j]) for i, j in pairs]))


def nearest_distance(image: np.ndarray, bank: np.ndarray) -> float:
    """RMSE from an image to the nearest image of a bank (K, H, W, 3)."""
    diff = bank.astype(float) / 255 - image.astype(float)[None] / 255
    return float(np.sqrt((diff**2).mean(axis=(1, 2, 3))).min())


@dataclass
class SceneScores:
    """One scene's goals, read back and measured."""

    readbacks: list[GoalReadback]
    diversity: float | None
    goal_bank_distances: list[float]
    input_bank_distance: float


def score_scene(scene, goals: np.ndarray, palette: Palette) -> SceneScores:
    """All metrics of the goals (N, H, W, 3) uint8 imagined for one `affordhub.metrics.scenes.Scene`."""
    return SceneScores(
        readbacks=score_goals(scene.image, scene.colors, goals, palette),
        diversity=diversity(goals),
        goal_bank_distances=[nearest_distance(goal, scene.bank) for goal in goals],
        input_bank_distance=nearest_distance(scene.image, scene.bank),
    )


def summarize(scores: list[SceneScores]) -> dict:
    """One table row over all scenes: rates are shares of goals (or of input objects for `objects_present`)."""
    readbacks = [r for s in scores for r in s.readbacks]
    goals = len(readbacks)
    moved = [r.max_displacement_m for r in readbacks if r.moved]
    diversities = [s.diversity for s in scores if s.diversity is not None]
    goal_distance = float(np.mean([d for s in scores for d in s.goal_bank_distances]))
    input_distance = float(np.mean([s.input_bank_distance for s in scores]))
    return {
        "scenes": len(scores),
        "goals": goals,
        "objects_present": sum(r.present for r in readbacks) / max(sum(r.objects for r in readbacks), 1),
        "goals_all_present": float(np.mean([r.all_present for r in readbacks])),
        "goals_inventing": float(np.mean([r.invented > 0 for r in readbacks])),
        "change_rate": float(np.mean([r.changed for r in readbacks])),
        "valid_change_rate": float(np.mean([r.valid_change for r in readbacks])),
        "stack_rate": float(np.mean([r.stacked > 0 for r in readbacks])),
        "push_rate": float(np.mean([r.moved > 0 and not r.stacked for r in readbacks])),
        "mean_move_cm": 100 * float(np.mean(moved)) if moved else None,
        "diversity_rmse": float(np.mean(diversities)) if diversities else None,
        "goal_to_reachable_rmse": goal_distance,
        "input_to_reachable_rmse": input_distance,
        "plausibility_ratio": goal_distance / input_distance if input_distance > 0 else None,
    }


def readback_dict(readback: GoalReadback) -> dict:
    """A JSON-ready dict of one readback, with its derived flags."""
    return {**asdict(readback), "changed": readback.changed, "valid_change": readback.valid_change}
