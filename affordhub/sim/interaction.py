"""Interaction statistics of an episode, computed from the true simulator state (numpy only, no MuJoCo).

Did the episode interact with anything? `interaction_stats` answers from the object centres over the episode:

- **moved**: an object's centre got more than `MOVED_DISTANCE` (2 cm) away from where it started (3-D,
  largest distance at any recorded step);
- **lifted**: an object's centre rose more than `LIFTED_HEIGHT` (3 cm) above its start height at some step;
- **stacked**: at the end, an object rests on another one (its bottom on the other's top within
  `RESTING_GAP_TOLERANCE`, its centre over the other's footprint) and is not touched by the fingers;
- **final displacement**: each object's distance (3-D) from its start at the end of the episode.

The envs record the object centres after every control step (and after the retreat) and put
`InteractionStats.as_dict()` into the final step's `info["interaction"]`; `affordhub eval`, `affordhub
simdata` and the exploration report them. `summarize_interactions` aggregates episodes into shares.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

MOVED_DISTANCE = 0.02  # m
LIFTED_HEIGHT = 0.03  # m
RESTING_GAP_TOLERANCE = 0.005  # m, |gap between centres - (half-height top + half-height bottom)|


@dataclass(frozen=True)
class InteractionStats:
    """What an episode did to its objects (index arrays refer to the scene's object order)."""

    moved_objects: tuple[int, ...]
    lifted_objects: tuple[int, ...]
    resting_on: tuple[tuple[int, int], ...]  # (top, bottom) pairs at the end of the episode
    max_displacement: tuple[float, ...]  # per object, m, largest distance from the start at any step
    final_displacement: tuple[float, ...]  # per object, m, distance from the start at the end
    max_lift: tuple[float, ...]  # per object, m, largest rise above the start height

    @property
    def moved(self) -> bool:
        """Some object moved more than `MOVED_DISTANCE` from its start."""
        return bool(self.moved_objects)

    @property
    def lifted(self) -> bool:
        """Some object was lifted more than `LIFTED_HEIGHT`."""
        return bool(self.lifted_objects)

    @property
    def stacked(self) -> bool:
        """Some object ends resting, released, on another one."""
        return bool(self.resting_on)

    def as_dict(self) -> dict:
        """A JSON-ready dict: the three flags, the final displacement (max over objects) and the per-object lists."""
        return {
            "moved": self.moved,
            "lifted": self.lifted,
            "stacked": self.stacked,
            "final_displacement": max(self.final_displacement, default=0.0),
            "moved_objects": list(self.moved_objects),
            "lifted_objects": list(self.lifted_objects),
            "resting_on": [list(pair) for pair in self.resting_on],
            "max_displacement_per_object": list(self.max_displacement),
            "final_displacement_per_object": list(self.final_displacement),
            "max_lift_per_object": list(self.max_lift),
        }


def resting_pairs(
    positions: np.ndarray,
    half_heights: Sequence[float],
    footprint_radii: Sequence[float] | None = None,
    touched: Sequence[bool] | None = None,
) -> list[tuple[int, int]]:
    """(top, bottom) pairs where object `top` rests on object `bottom` in the (n, 3) object centres `positions`.

    `half_heights`: each object's half-height (centre to bottom face; all affordhub shapes are upright).
    `footprint_radii`: how far from the bottom object's centre (xy) the top's centre may be and still be
    supported (default: the bottom's half-height, i.e. a cube's half-side). `touched[i]`: the fingers touch
    object i (then it is held, not resting).
    """
    positions = np.asarray(positions, dtype=float)
    half = np.asarray(half_heights, dtype=float)
    radii = half if footprint_radii is None else np.asarray(footprint_radii, dtype=float)
    pairs = []
    for top in range(len(positions)):
        if touched is not None and touched[top]:
            continue
        for bottom in range(len(positions)):
            if bottom == top:
                continue
            gap = positions[top, 2] - positions[bottom, 2]
            if abs(gap - (half[top] + half[bottom])) >= RESTING_GAP_TOLERANCE:
                continue
            if np.linalg.norm(positions[top, :2] - positions[bottom, :2]) < radii[bottom]:
                pairs.append((top, bottom))
    return pairs


def interaction_stats(
    positions: np.ndarray | Iterable[np.ndarray],
    half_heights: Sequence[float],
    footprint_radii: Sequence[float] | None = None,
    touched_at_end: Sequence[bool] | None = None,
) -> InteractionStats:
    """The interaction statistics of an episode from its object centres, (T, n, 3) with T >= 1 (the start first).

    `half_heights`, `footprint_radii` and `touched_at_end` are as in `resting_pairs`, for the last step.
    """
    trajectory = np.asarray(list(positions) if not isinstance(positions, np.ndarray) else positions, dtype=float)
    if trajectory.ndim != 3 or trajectory.shape[-1] != 3 or len(trajectory) == 0:
        raise ValueError(f"positions must have shape (T >= 1, n, 3), got {trajectory.shape}")
    if len(half_heights) != trajectory.shape[1]:
        raise ValueError(f"{len(half_heights)} half-heights for {trajectory.shape[1]} objects")
    start = trajectory[0]
    distance = np.linalg.norm(trajectory - start, axis=-1)  # (T, n)
    rise = trajectory[:, :, 2] - start[:, 2]
    max_displacement = distance.max(axis=0)
    max_lift = np.maximum(rise.max(axis=0), 0.0)
    return InteractionStats(
        moved_objects=tuple(int(i) for i in np.flatnonzero(max_displacement > MOVED_DISTANCE)),
        lifted_objects=tuple(int(i) for i in np.flatnonzero(max_lift > LIFTED_HEIGHT)),
        resting_on=tuple(resting_pairs(trajectory[-1], half_heights, footprint_radii, touched_at_end)),
        max_displacement=tuple(float(x) for x in max_displacement),
        final_displacement=tuple(float(x) for x in distance[-1]),
        max_lift=tuple(float(x) for x in max_lift),
    )


def format_interaction(summary: dict) -> str:
    """`moved 85%, lifted 10%, stacked 0%, final displacement 6.1 cm` from `summarize_interactions` output."""
    return (
        f"moved {100 * summary['moved']:.0f}%, lifted {100 * summary['lifted']:.0f}%, stacked "
        f"{100 * summary['stacked']:.0f}%, final displacement {100 * summary['mean_final_displacement']:.1f} cm"
    )


def summarize_interactions(episodes: Iterable[InteractionStats | dict]) -> dict:
    """Shares over episodes: `moved`, `lifted`, `stacked` (fractions in [0, 1]), the mean and median final
    displacement (max over objects, m) and `episodes`. Accepts `InteractionStats` or their `as_dict()`."""
    rows = [e.as_dict() if isinstance(e, InteractionStats) else e for e in episodes]
    if not rows:
        return {
            "episodes": 0,
            "moved": 0.0,
            "lifted": 0.0,
            "stacked": 0.0,
            "mean_final_displacement": 0.0,
            "median_final_displacement": 0.0,
        }
    final = np.array([float(r["final_displacement"]) for r in rows])
    return {
        "episodes": len(rows),
        "moved": float(np.mean([bool(r["moved"]) for r in rows])),
        "lifted": float(np.mean([bool(r["lifted"]) for r in rows])),
        "stacked": float(np.mean([bool(r["stacked"]) for r in rows])),
        "mean_final_displacement": float(final.mean()),
        "median_final_displacement": float(np.median(final)),
    }
