"""Where a goal sampler puts objects, against the held-out pairs: a two-sample distance, per-object rates, bits.

Every goal read back by colour (`goal_quality.read_goal`) gives a **move feature**: the displacement of the
object it moved most (rows, columns, in cm of the table plane) and how far from the other objects' places that
object ends (cm; 0 on top of one, a stack seen from above). Over all scenes, the sampler's features and the
held-out pairs' (one real interaction per scene) are two samples; their **energy distance**

    E = 2 mean |x - y| - mean |x - x'| - mean |y - y'|   (V-statistics: every pair, a point with itself included)

is 0 exactly when the two samples have the same distribution of features (a sampler that returns every scene's
real goal scores 0) and grows as they differ in where objects go, how far, and whether they land on another
object. It needs no likelihood, so it scores any sampler, learned or written, the same way. Goals in which no
object of the input can be read back have no feature; their share is reported (`unreadable_moves`).

Per object colour: the share of the goals of scenes holding that object in which it is kept (present in its
colour, or covered by a stack) and in which it is the one that moves.

`held_out_move_bits`: for an affordance policy whose prior draws a move (`prior_move_radius`), the prior's
negative log-likelihood of the held-out pairs' own moves, in bits per move (the offset given the named cells,
as training reports it, `offset_bits`), with the plan's bits per cell; a uniform draw over the (2R+1)^2 offsets
scores log2((2R+1)^2) bits (8.17 for R = 8).
"""

from __future__ import annotations

import math

import numpy as np

from affordhub.metrics.goal_quality import GoalReadback


def move_features(readbacks: list[GoalReadback]) -> np.ndarray:
    """(K, 3) cm: displacement rows, columns and clearance of each readable goal's mover (K <= len(readbacks)).

    A scene with a single object has no clearance; 0 stands in for it, the same for every sampler.
    """
    rows = [
        (100 * r.move_m[0], 100 * r.move_m[1], 100 * (r.clearance_m or 0.0)) for r in readbacks if r.mover is not None
    ]
    return np.array(rows, dtype=float).reshape(-1, 3)


def energy_distance(x: np.ndarray, y: np.ndarray) -> float | None:
    """The energy distance (V-statistic) between samples x (n, d) and y (m, d); None when either is empty."""
    if not len(x) or not len(y):
        return None

    def mean_distance(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).mean())

    return max(0.0, 2 * mean_distance(x, y) - mean_distance(x, x) - mean_distance(y, y))


def distribution_row(readbacks: list[GoalReadback], reference: list[GoalReadback]) -> dict:
    """The where-objects-go figures of one sampler's readbacks against the held-out pairs' `reference`."""
    features = move_features(readbacks)
    return {
        "move_energy_cm": energy_distance(features, move_features(reference)),
        "unreadable_moves": 1 - len(features) / len(readbacks) if readbacks else None,
        "per_object": per_object_rates(readbacks),
    }


def per_object_rates(readbacks: list[GoalReadback]) -> dict[str, dict]:
    """{colour: {"goals", "kept", "moved"}}: of the goals of scenes holding that object, how many, and the share
    that keep it and the share in which it is the object that moved (>= 2 cm, or onto another)."""
    rates: dict[str, dict] = {}
    for color in sorted({c for r in readbacks for c in r.colors}):
        holding = [r for r in readbacks if color in r.colors]
        rates[color] = {
            "goals": len(holding),
            "kept": float(np.mean([color in r.present_colors for r in holding])),
            "moved": float(np.mean([r.mover == color and r.moved > 0 for r in holding])),
        }
    return rates


def held_out_move_bits(sampler, current, goal) -> dict:
    """The prior's bits on the held-out pairs (current, goal) (B, 3, H, W) in [0, 1]; {} for samplers without one.

    For a move prior: `move_bits` (the offset, bits per move), `plan_bits` (bits per plan cell) and
    `uniform_move_bits`; for another affordance prior: `bits_per_code` of the goal codes.
    """
    config = getattr(sampler, "config", None)
    if not (hasattr(sampler, "prior") and hasattr(sampler, "change_plan") and getattr(config, "stage", "") == "prior"):
        return {}
    from affordhub.keys import OBS_GOAL_IMAGE, OBS_IMAGE
    from affordhub.training.metrics import evaluate_prior

    device = getattr(sampler, "device", "cpu")
    bits = evaluate_prior(sampler, [{OBS_IMAGE: current.to(device), OBS_GOAL_IMAGE: goal.to(device)}])
    if "offset_bits" not in bits:
        return bits
    offsets = (2 * config.prior_move_radius + 1) ** 2
    return {
        "move_bits": bits["offset_bits"],
        "plan_bits": bits.get("plan_bits"),
        "uniform_move_bits": math.log2(offsets),
    }
